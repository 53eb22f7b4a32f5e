"""Task-space and joint-space tracking controllers (Sec. 3.5.1).

Pure numpy; no Drake import.  Each function turns a reference and the
estimated state into a desired acceleration, the ``b`` entries of the
stacked whole-body QP objective (eq. 3.17):

* :func:`joint_pd` -- joint-space PD with feedforward (eq. 3.21), used for
  the arms, waist and head.
* :func:`cartesian_pd` -- 6-DOF Cartesian PD with feedforward (eq. 3.22),
  used for the swing foot and the pelvis orientation.  Optional integral
  terms on the position / axis-angle errors implement the unlisted integral
  feedback of Sec. 3.7 (gains diag(100,100,100) for the swing foot linear and
  angular objectives, diag(50,50,30) for the pelvis orientation).
* :func:`min_jerk` / :class:`MinJerk` -- the piecewise 5th-order
  minimum-jerk references of Sec. 3.5.1 (zero end velocity and
  acceleration).

Vectors are world-frame; angular quantities use the axis-angle error
``theta e_hat`` of eq. 3.22, with ``R_r R^T = exp([theta e_hat]x)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np


def min_jerk(t: float, t0: float, t1: float, p0, p1):
    """Quintic minimum-jerk blend from ``p0`` at ``t0`` to ``p1`` at ``t1``.

    Returns (p, v, a); constant (zero derivatives) outside [t0, t1].
    """
    p0 = np.asarray(p0, dtype=float)
    d = np.asarray(p1, dtype=float) - p0
    T = float(t1 - t0)
    if T <= 0.0:
        s = 1.0 if t >= t1 else 0.0
        return p0 + s * d, 0.0 * d, 0.0 * d
    s = min(max((t - t0) / T, 0.0), 1.0)
    inside = 1.0 if t0 <= t <= t1 else 0.0
    s2 = s * s
    h = s2 * s * (10.0 - 15.0 * s + 6.0 * s2)
    hd = 30.0 * s2 * (1.0 - s) ** 2 / T * inside
    hdd = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / (T * T) * inside
    return p0 + h * d, hd * d, hdd * d


@dataclass(frozen=True)
class MinJerk:
    """A stored minimum-jerk segment; ``__call__(t)`` gives (p, v, a)."""
    t0: float
    t1: float
    p0: np.ndarray
    p1: np.ndarray

    def __call__(self, t: float):
        return min_jerk(t, self.t0, self.t1, self.p0, self.p1)


def joint_pd(q_r, qd_r, qdd_r, q, qd, k_q, b_q) -> np.ndarray:
    """Desired joint accelerations (eq. 3.21):

    qdd_d = qdd_r + k_q (q_r - q) + b_q (qd_r - qd).
    """
    return (np.asarray(qdd_r, float) + np.asarray(k_q) * (
        np.asarray(q_r, float) - np.asarray(q, float))
        + np.asarray(b_q) * (np.asarray(qd_r, float)
                             - np.asarray(qd, float)))


def rotation_error(R_r: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Axis-angle ``theta e_hat`` (world frame) with R_r = exp(.) R."""
    E = R_r @ R.T
    # Scalars (math, not numpy 0-d arrays): the same arithmetic, faster.
    (e00, e01, e02), (e10, e11, e12), (e20, e21, e22) = E.tolist()
    c = 0.5 * (e00 + e11 + e22 - 1.0)
    c = min(max(c, -1.0), 1.0)
    theta = math.acos(c)
    w = 0.5 * np.array([e21 - e12, e02 - e20, e10 - e01])
    if theta < 1e-8:
        return w  # first order: sin(theta) ~ theta
    if np.pi - theta < 1e-6:
        # Near pi: axis from the symmetric part (rare; references are
        # close to the state in every behaviour here).
        B = 0.5 * (E + np.eye(3))
        axis = np.sqrt(np.maximum(np.diag(B), 0.0))
        k = int(np.argmax(axis))
        axis = B[:, k] / max(axis[k], 1e-12)
        return theta * axis / np.linalg.norm(axis)
    return theta / math.sin(theta) * w


def cartesian_pd(p_r, v_r, a_r, p, v, K, B, integral=None, K_i=None):
    """Linear part of eq. 3.22: a_r + K (p_r - p) + B (v_r - v)
    [+ K_i int(p_r - p) dt, the Sec. 3.7 integral term]."""
    out = (np.asarray(a_r, float) + np.asarray(K) * (
        np.asarray(p_r, float) - np.asarray(p, float))
        + np.asarray(B) * (np.asarray(v_r, float) - np.asarray(v, float)))
    if integral is not None and K_i is not None:
        out = out + np.asarray(K_i) * np.asarray(integral, float)
    return out


def orientation_pd(R_r, w_r, wd_r, R, w, K, B, integral=None, K_i=None):
    """Angular part of eq. 3.22: wd_r + K_R (theta e_hat) + B_R (w_r - w)
    [+ K_i int(theta e_hat) dt]."""
    e = rotation_error(np.asarray(R_r, float), np.asarray(R, float))
    return cartesian_pd(np.zeros(3) + e, w_r, wd_r, np.zeros(3), w, K, B,
                        integral, K_i)


def clamp_integral(value, limit) -> np.ndarray:
    """Anti-windup: each integral component clamped to +-limit."""
    return np.clip(np.asarray(value, float), -np.asarray(limit),
                   np.asarray(limit))


@dataclass
class TaskReferences:
    """Everything a behaviour asks of the whole-body controller at one time.

    Attributes:
        support: (2,) contact weights [left, right] in [0, 1]: 0 = swing
            (no contact, swing-foot task), 1 = full contact; in between the
            foot's contact forces are capped at that fraction (unloading).
        dcm: (3,) reference DCM xi_r (m, world).
        dcm_dot: (3,) its rate (m/s).
        omega, omega_dot: DCM natural frequency (1/s) and its rate.
        foot_p, foot_v, foot_a: (2, 3) sole-frame origin references.
        foot_R: (2, 3, 3) sole orientation references; foot_w, foot_wd
            (2, 3) angular velocity and acceleration references.
        pelvis_R, pelvis_w, pelvis_wd: pelvis orientation reference.
        q, qd, qdd: (30,) joint references (port order).
        heel_contacts: None (both feet :data:`HEEL_ON`: the default, no
            cost) or (2,) per foot [left, right] one of :data:`HEEL_ON`
            (the four sole corners), :data:`HEEL_AT_TOE` (the two heel
            points moved to the toe line, same y: the foot's CoP is
            bounded on the toe line) or :data:`HEEL_OFF` (the heel points
            carry no force and have no contact task: the foot pivots about
            its two toe points).  The toe-off of Sec. 3.5.2.
        foot_hold: None, or (2,) bools: a foot in contact whose flag is set
            also tracks ``foot_R`` / ``foot_w`` / ``foot_wd`` (the
            swing-foot angular task), so a pivoting foot stops rotating
            (Sec. 3.5.2, the critical toe pitch).
    """
    support: np.ndarray
    dcm: np.ndarray
    dcm_dot: np.ndarray
    omega: float
    omega_dot: float
    foot_p: np.ndarray
    foot_v: np.ndarray
    foot_a: np.ndarray
    foot_R: np.ndarray
    foot_w: np.ndarray
    foot_wd: np.ndarray
    pelvis_R: np.ndarray
    pelvis_w: np.ndarray
    pelvis_wd: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    heel_contacts: Optional[tuple] = None
    foot_hold: Optional[tuple] = None


#: ``TaskReferences.heel_contacts`` states of one foot (Sec. 3.5.2).
HEEL_ON = 0
HEEL_AT_TOE = 1
HEEL_OFF = 2
