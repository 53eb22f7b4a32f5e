"""Actuation geometry of THOR's leg SEAs (pure numpy, no Drake import).

Every leg joint of THOR is driven by linear series elastic actuators
(Sec. 2.3.1).  This module maps between actuator space (lengths ``l``,
velocities ``ldot``, forces ``f``) and joint space (``q``, ``qdot``,
``tau``) for the three kinds of mechanism:

* :class:`ParallelMechanism` -- the 2-DOF hip yaw-roll and ankle pitch-roll
  assemblies: a universal joint driven by two linear actuators
  (Sec. 2.3.3, eqs. 2.1-2.9).
* :class:`LeverMechanism` -- the serial hip pitch and knee pitch joints, one
  actuator each.  The dissertation does not analyse their Hoken mechanisms
  (Sec. 2.3.1); here each is modelled as a plain lever (stated assumption,
  see ``docs/mechanisms.md``).
* :class:`LegActuation` -- all 12 leg actuators at once, vectorised for the
  1-2 kHz control loop.  Actuator slot ``i`` belongs to joint
  ``conventions.LEG_JOINTS[i]``.

Geometry and sign conventions
    A mechanism joins an *upper* link (pelvis, thigh, shank) to a *lower*
    link (hip output, thigh, shank, foot).  All vectors are expressed in the
    upper link's frame with the origin at the joint centre.  Actuator ``i``
    runs from the attachment point ``p_i`` (fixed in the upper link) to the
    moment-arm point ``r_i(q) = R(q) r0_i`` (fixed in the lower link).  Its
    length is ``l_i = |r_i - p_i|`` and a positive force ``f_i`` *pushes*
    (tends to lengthen the actuator), so by virtual work ``tau = J^T f``
    with ``J = dl/dq`` (eqs. 2.2-2.3).

Universal joint
    ``R(q) = R_a1(q1) R_a2(q2)``: the first axis is fixed in the upper link,
    the second axis is carried by the first rotation.  Hence
    ``e1 = e0_1`` (NOT rotated) and ``e2 = R_a1(q1) e0_2 = R(q) e0_2``, and
    ``J[i, j] = (r_i x n_i) . e_j`` -- eq. 2.7 with the first axis left
    unrotated.  Eq. 2.4 read literally rotates both axes by ``R(q)``, which
    is not ``dl/dq`` once ``q2 != 0``.

AutoDiff
    :class:`ParallelMechanism` and :class:`LeverMechanism` use only
    elementwise numpy operations and explicit 2x2 algebra, so ``lengths``,
    ``jacobian``, ``torques_from_forces``, ``forces_from_torques`` and
    ``joint_velocities_from_actuator_velocities`` also evaluate on
    ``dtype=object`` arrays of ``pydrake.autodiffutils.AutoDiffXd``.
    :class:`LegActuation` has a fast float path and falls back to the
    per-mechanism code for object arrays.

Units: m, rad, N, N*m, m/s, rad/s.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Sequence

import numpy as np

from thor_drake import conventions
from thor_drake.errors import ThorInputError

#: Peak actuator force [N] (Table 2.2, "Max Force").
ACTUATOR_MAX_FORCE_N = 2225.0
#: Continuous actuator force [N] (Table 2.2).
ACTUATOR_CONTINUOUS_FORCE_N = 640.0
#: Maximum actuator linear speed [m/s] (Sec. 2.3.1).
ACTUATOR_MAX_SPEED_M_S = 0.2
#: Ball screw pitch gamma [m/rev] (Table 2.2).
BALL_SCREW_PITCH_M = 0.002
#: Motor pulley ratio b (Table 2.2).
MOTOR_PULLEY_RATIO = 3.0
#: Series spring stiffness k_S [N/m] (Table 2.2: 655 N/mm).
SPRING_STIFFNESS_N_M = 655.0e3

_AXES = {"x": 0, "y": 1, "z": 2}
_DEG = math.pi / 180.0


def _unit(axis: str) -> np.ndarray:
    e = np.zeros(3)
    e[_AXES[axis]] = 1.0
    return e


def _rotation(axis: str, c, s) -> np.ndarray:
    """Rotation matrix about a coordinate axis from (cos, sin).

    Built elementwise so ``c``, ``s`` may be AutoDiffXd scalars.
    """
    if axis == "x":
        rows = [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
    elif axis == "y":
        rows = [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
    else:
        rows = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    return np.array(rows)


def _cross_columns(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Column-wise cross product of (3, k) arrays (object-dtype safe)."""
    return np.array([a[1] * b[2] - a[2] * b[1],
                     a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _check_vector(name: str, value, n: int) -> np.ndarray:
    """Returns ``value`` as an (n,) array; ThorInputError on bad input.

    Object arrays (AutoDiffXd) are passed through without the finiteness
    check.
    """
    arr = np.asarray(value)
    if arr.shape != (n,):
        raise ThorInputError(
            f"{name} must have shape ({n},), got shape {arr.shape}")
    if arr.dtype == object:
        return arr
    try:
        arr = arr.astype(float, copy=False)
    except (TypeError, ValueError) as exc:
        raise ThorInputError(f"{name} must be numeric, got {value!r}") from exc
    if not np.isfinite(arr).all():
        raise ThorInputError(f"{name} must be finite, got {arr!r}")
    return arr


def _vec3(name: str, v) -> tuple[float, float, float]:
    arr = np.asarray(v, dtype=float)
    if arr.shape != (3,) or not np.isfinite(arr).all():
        raise ThorInputError(f"{name} must be 3 finite numbers, got {v!r}")
    return tuple(float(x) for x in arr)


def _mirror_name(name: str) -> str:
    if name.startswith("l_"):
        return "r_" + name[2:]
    if name.startswith("r_"):
        return "l_" + name[2:]
    return name


def _mirror_point(v) -> tuple[float, float, float]:
    """Reflection through the sagittal (x-z) plane: y -> -y."""
    return (v[0], -v[1], v[2])


def _mirror_sign(joint_name: str) -> float:
    """-1 for joints whose angle flips under mirroring (conventions.py)."""
    base = joint_name[2:] if joint_name[:2] in ("l_", "r_") else joint_name
    return -1.0 if base in conventions.MIRRORED_SUFFIXES else 1.0


# ---------------------------------------------------------------------------
# Parameters
# ---------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class ParallelMechanismParams:
    """Geometry of one 2-DOF universal joint driven by two linear SEAs.

    All points in metres, in the upper link's frame at q = 0, origin at the
    universal joint centre.

    Args:
        name: Mechanism name, e.g. ``"l_hip"``; actuators are named
            ``f"{name}_act1"`` and ``f"{name}_act2"``.
        joint_names: Names of (q1, q2), e.g. ``("l_hip_yaw", "l_hip_roll")``.
        first_axis: Coordinate axis ("x", "y" or "z") of q1, fixed in the
            upper link.
        second_axis: Coordinate axis of q2 at q = 0; it is carried by the
            q1 rotation, so R(q) = R_first(q1) R_second(q2).
        attachment_points: (p_1, p_2), upper-link actuator ends.
        moment_arms: (r0_1, r0_2), lower-link actuator ends at q = 0
            (eq. 2.4's r_{0,i}).
        q_lower: Lower joint limits [rad] (Table 2.1).
        q_upper: Upper joint limits [rad] (Table 2.1).
    """

    name: str
    joint_names: tuple[str, str]
    first_axis: str
    second_axis: str
    attachment_points: tuple[tuple[float, float, float],
                             tuple[float, float, float]]
    moment_arms: tuple[tuple[float, float, float],
                       tuple[float, float, float]]
    q_lower: tuple[float, float]
    q_upper: tuple[float, float]

    def __post_init__(self):
        for ax in (self.first_axis, self.second_axis):
            if ax not in _AXES:
                raise ThorInputError(
                    f"{self.name}: axis must be 'x', 'y' or 'z', got {ax!r}")
        if self.first_axis == self.second_axis:
            raise ThorInputError(
                f"{self.name}: universal joint axes must differ")
        for i in range(2):
            _vec3(f"{self.name}.attachment_points[{i}]",
                  self.attachment_points[i])
            _vec3(f"{self.name}.moment_arms[{i}]", self.moment_arms[i])
            if not self.q_lower[i] < self.q_upper[i]:
                raise ThorInputError(
                    f"{self.name}: q_lower[{i}] must be < q_upper[{i}]")

    @property
    def nominal_lengths(self) -> np.ndarray:
        """Actuator lengths at q = 0 [m] (derived, |r0_i - p_i|)."""
        p = np.asarray(self.attachment_points)
        r = np.asarray(self.moment_arms)
        return np.linalg.norm(r - p, axis=1)

    def mirrored(self) -> "ParallelMechanismParams":
        """The other leg's mechanism: reflection through the x-z plane.

        Points get y -> -y; joint names swap l_/r_; the limits of mirrored
        joints (hip yaw, hip roll, ankle roll) map (lo, hi) -> (-hi, -lo).
        With the same joint axes this gives
        ``l_mirrored(q) = l(diag(s) q)``, s = -1 for mirrored joints.
        """
        lo, hi = [], []
        for j, jn in enumerate(self.joint_names):
            if _mirror_sign(jn) < 0:
                a, b = conventions.mirror_limits(self.q_lower[j],
                                                 self.q_upper[j])
            else:
                a, b = self.q_lower[j], self.q_upper[j]
            lo.append(a)
            hi.append(b)
        return dataclasses.replace(
            self,
            name=_mirror_name(self.name),
            joint_names=tuple(_mirror_name(n) for n in self.joint_names),
            attachment_points=tuple(
                _mirror_point(p) for p in self.attachment_points),
            moment_arms=tuple(_mirror_point(r) for r in self.moment_arms),
            q_lower=tuple(lo), q_upper=tuple(hi))


@dataclasses.dataclass(frozen=True)
class LeverMechanismParams:
    """Geometry of a 1-DOF joint driven by one linear SEA through a lever.

    The actuator runs from ``attachment_point`` (fixed in the upper link) to
    ``crank_point`` (fixed in the lower link, rotating about ``axis``
    through the joint centre).  Metres, upper-link frame at q = 0.

    Args:
        name: Actuator name, e.g. ``"l_knee_pitch_act"``.
        joint_name: e.g. ``"l_knee_pitch"``.
        axis: Coordinate axis of the revolute joint ("y" for pitch).
        attachment_point: Upper-link actuator end p.
        crank_point: Lower-link actuator end r0 at q = 0.
        q_lower: Lower joint limit [rad].
        q_upper: Upper joint limit [rad].
    """

    name: str
    joint_name: str
    axis: str
    attachment_point: tuple[float, float, float]
    crank_point: tuple[float, float, float]
    q_lower: float
    q_upper: float

    def __post_init__(self):
        if self.axis not in _AXES:
            raise ThorInputError(
                f"{self.name}: axis must be 'x', 'y' or 'z', got "
                f"{self.axis!r}")
        _vec3(f"{self.name}.attachment_point", self.attachment_point)
        _vec3(f"{self.name}.crank_point", self.crank_point)
        if not self.q_lower < self.q_upper:
            raise ThorInputError(f"{self.name}: q_lower must be < q_upper")

    @property
    def nominal_length(self) -> float:
        """Actuator length at q = 0 [m] (derived)."""
        return float(np.linalg.norm(np.subtract(self.crank_point,
                                                self.attachment_point)))

    def mirrored(self) -> "LeverMechanismParams":
        """The other leg's lever (pitch joints: same angles, y -> -y)."""
        return dataclasses.replace(
            self, name=_mirror_name(self.name),
            joint_name=_mirror_name(self.joint_name),
            attachment_point=_mirror_point(self.attachment_point),
            crank_point=_mirror_point(self.crank_point))


# THOR defaults ------------------------------------------------------------
#
# The dissertation gives no actuator geometry, only the resulting torque
# capacity (Table 2.1).  The points below were found offline with
# scipy.optimize.differential_evolution (seeded; script in
# docs/mechanisms.md, Appendix) minimising the squared log-error between
# the achieved and the Table 2.1 capacity ranges on a 15x15 grid over the
# Table 2.1 joint ranges, subject to plausibility penalties: |p_i| in
# [0.11, 0.34] m, |r0_i| in [0.04, 0.14] m, actuator length in
# [0.21, 0.44] m over the range, actuator ends >= 6 cm apart, and
# |det J| / (|row1| |row2|) >= 0.35 (non-singular).  Rounded to 0.1 mm.
# Hip: 12 free coordinates, seed 0; ankle: y-symmetric layout (6 free
# coordinates), seed 1.  Achieved vs Table 2.1: docs/mechanisms.md Sec. 4.

#: Left hip yaw-roll (Sec. 2.3.3; ranges Table 2.1).  Upper link = pelvis,
#: q = [yaw, roll], R = Rz(yaw) Rx(roll).  Both pelvis points lie above the
#: joint and medial to it (y <= 0.05 m for the left hip).
LEFT_HIP_PARAMS = ParallelMechanismParams(
    name="l_hip",
    joint_names=("l_hip_yaw", "l_hip_roll"),
    first_axis="z", second_axis="x",
    attachment_points=((-0.0190, 0.0153, 0.2480),
                       (-0.0060, -0.1300, 0.2872)),
    moment_arms=((0.0231, -0.0602, -0.0151),
                 (-0.1265, 0.0285, -0.0468)),
    q_lower=(-20 * _DEG, -30 * _DEG),   # Table 2.1
    q_upper=(45 * _DEG, 45 * _DEG))     # Table 2.1

#: Left ankle pitch-roll.  Upper link = shank, q = [pitch, roll],
#: R = Ry(pitch) Rx(roll).  Symmetric "heel lever" layout: both actuators
#: hang at the sides of the shank (y = +-9.3 cm, 27.7 cm above the ankle)
#: and push on levers 5.9 cm behind the ankle axis.
LEFT_ANKLE_PARAMS = ParallelMechanismParams(
    name="l_ankle",
    joint_names=("l_ankle_pitch", "l_ankle_roll"),
    first_axis="y", second_axis="x",
    attachment_points=((0.0, 0.0933, 0.2766),
                       (0.0, -0.0933, 0.2766)),
    moment_arms=((-0.0594, 0.0529, 0.0300),
                 (-0.0594, -0.0529, 0.0300)),
    q_lower=(-55 * _DEG, -30 * _DEG),   # Table 2.1
    q_upper=(35 * _DEG, 30 * _DEG))     # Table 2.1


def _lever_points(theta_p_deg: float, rho_p: float, theta_r_deg: float,
                  rho_r: float):
    """Points in the x-z plane at polar angle theta from +z toward +x.

    A rotation about +y by q adds q to theta, so this is the natural
    parameterisation for pitch levers.
    """
    tp, tr = theta_p_deg * _DEG, theta_r_deg * _DEG
    return ((rho_p * math.sin(tp), 0.0, rho_p * math.cos(tp)),
            (rho_r * math.sin(tr), 0.0, rho_r * math.cos(tr)))


# Serial levers (stated assumption; the Hoken mechanism is not modelled).
# One end sits 0.09 m from the joint axis (the crank / horn), the other
# 0.30 m away along the link carrying the actuator body.  With
# phi = angle(r) - angle(p) the moment arm is
# |p| |r| sin(phi) / l, which is symmetric in |p|, |r|.  Over a 130 deg
# range its minimum is largest (38 mm; peak 90 mm) when phi sweeps
# [17.7, 147.7] deg (1-D search, docs/mechanisms.md).
_HIP_P, _HIP_R = _lever_points(62.3, 0.09, 180.0, 0.30)
#: Left hip pitch, about +y, range [-100, 30] deg (flexion negative: the
#: thigh swings forward).  Horn on the hip-roll output link, 9 cm from the
#: axis, ahead of and above it; actuator end 30 cm down the thigh.
#: phi = q + 117.7 deg.
LEFT_HIP_PITCH_PARAMS = LeverMechanismParams(
    name="l_hip_pitch_act", joint_name="l_hip_pitch", axis="y",
    attachment_point=_HIP_P, crank_point=_HIP_R,
    q_lower=-100 * _DEG, q_upper=30 * _DEG)
_KNEE_P, _KNEE_R = _lever_points(0.0, 0.30, 17.7, 0.09)
#: Left knee pitch, about +y, range [0, 130] deg (positive = flexion: the
#: foot goes back).  Actuator anchored on the thigh 30 cm above the knee,
#: pushing a 9 cm crank on the shank that points 17.7 deg forward of
#: straight up at q = 0.  phi = q + 17.7 deg.
LEFT_KNEE_PITCH_PARAMS = LeverMechanismParams(
    name="l_knee_pitch_act", joint_name="l_knee_pitch", axis="y",
    attachment_point=_KNEE_P, crank_point=_KNEE_R,
    q_lower=0.0, q_upper=130 * _DEG)


# ---------------------------------------------------------------------------
# Mechanisms
# ---------------------------------------------------------------------------

class ParallelMechanism:
    """One 2-DOF universal joint driven by two linear SEAs (Sec. 2.3.3).

    Rows of J index actuators, columns index joints; ``J = dl/dq``.
    """

    num_dofs = 2

    def __init__(self, params: ParallelMechanismParams):
        self.params = params
        self.name = params.name
        self.joint_names = tuple(params.joint_names)
        self.actuator_names = (f"{params.name}_act1", f"{params.name}_act2")
        self.q_lower = np.array(params.q_lower, dtype=float)
        self.q_upper = np.array(params.q_upper, dtype=float)
        self._a1, self._a2 = params.first_axis, params.second_axis
        self._e1 = _unit(self._a1)
        self._e2_0 = _unit(self._a2)
        # Columns are actuators: p[:, i] = p_i, r0[:, i] = r0_i.
        self._p = np.array(params.attachment_points, dtype=float).T
        self._r0 = np.array(params.moment_arms, dtype=float).T

    def _geometry(self, q):
        R1 = _rotation(self._a1, np.cos(q[0]), np.sin(q[0]))
        R2 = _rotation(self._a2, np.cos(q[1]), np.sin(q[1]))
        r = (R1 @ R2) @ self._r0          # (eq. 2.4) r_i = R(q) r0_i
        d = r - self._p
        l = np.sqrt((d * d).sum(axis=0))  # (eq. 2.1) l_i = |r_i - p_i|
        return R1, r, d, l

    def lengths(self, q) -> np.ndarray:
        """Actuator lengths l(q), shape (2,) [m]."""
        q = _check_vector(f"{self.name} q", q, 2)
        return self._geometry(q)[3]

    def jacobian(self, q) -> np.ndarray:
        """J = dl/dq, shape (2, 2) (eq. 2.7, first axis unrotated)."""
        q = _check_vector(f"{self.name} q", q, 2)
        R1, r, d, l = self._geometry(q)
        n = d / l                                   # (eq. 2.5)
        m = _cross_columns(r, n)                    # r_i x n_i
        e2 = R1 @ self._e2_0                        # second axis, carried
        E = np.array([self._e1, e2]).T              # [e1 e2]
        return m.T @ E                              # (eq. 2.7)

    def torques_from_forces(self, q, f) -> np.ndarray:
        """tau = J^T f (eq. 2.3); f > 0 pushes."""
        f = _check_vector(f"{self.name} f", f, 2)
        J = self.jacobian(q)
        return np.array([J[0, 0] * f[0] + J[1, 0] * f[1],
                         J[0, 1] * f[0] + J[1, 1] * f[1]])

    def forces_from_torques(self, q, tau) -> np.ndarray:
        """f = J^-T tau (eq. 2.9), explicit 2x2 inverse."""
        tau = _check_vector(f"{self.name} tau", tau, 2)
        J = self.jacobian(q)
        a, b, c, d = J[0, 0], J[0, 1], J[1, 0], J[1, 1]
        det = a * d - b * c
        return np.array([(d * tau[0] - c * tau[1]) / det,
                         (a * tau[1] - b * tau[0]) / det])

    def joint_velocities_from_actuator_velocities(self, q, ldot) -> np.ndarray:
        """qdot = J^-1 ldot (eq. 2.8), explicit 2x2 inverse."""
        ldot = _check_vector(f"{self.name} ldot", ldot, 2)
        J = self.jacobian(q)
        a, b, c, d = J[0, 0], J[0, 1], J[1, 0], J[1, 1]
        det = a * d - b * c
        return np.array([(d * ldot[0] - b * ldot[1]) / det,
                         (a * ldot[1] - c * ldot[0]) / det])

    def joint_positions_from_lengths(self, l, q_guess=None) -> np.ndarray:
        """Inverse position kinematics q(l) by damped Newton (float only).

        Tries ``q_guess`` (if given), the range centre and the range
        corners; returns the first solution within the joint range
        (widened by 0.1 rad).

        Raises:
            ThorInputError: bad input, or no q in the range gives ``l``.
        """
        l = _check_vector(f"{self.name} lengths", l, 2)
        starts = []
        if q_guess is not None:
            starts.append(_check_vector(f"{self.name} q_guess", q_guess, 2))
        lo, hi = self.q_lower, self.q_upper
        starts.append(0.5 * (lo + hi))
        starts += [np.array([a, b]) for a in (lo[0], hi[0])
                   for b in (lo[1], hi[1])]
        for q0 in starts:
            q = _newton(self, l, np.array(q0, dtype=float))
            if q is not None and np.all(q >= lo - 0.1) and np.all(
                    q <= hi + 0.1):
                return q
        raise ThorInputError(
            f"{self.name}: actuator lengths {l.tolist()} m are unreachable "
            f"within the joint range")


class LeverMechanism:
    """One revolute joint driven by one linear SEA through a lever.

    Same methods as :class:`ParallelMechanism` with shapes (1,) / (1, 1).
    """

    num_dofs = 1

    def __init__(self, params: LeverMechanismParams):
        self.params = params
        self.name = params.name
        self.joint_names = (params.joint_name,)
        self.actuator_names = (params.name,)
        self.q_lower = np.array([params.q_lower], dtype=float)
        self.q_upper = np.array([params.q_upper], dtype=float)
        self._axis = params.axis
        self._e = _unit(params.axis)
        self._p = np.array(params.attachment_point, dtype=float)
        self._r0 = np.array(params.crank_point, dtype=float)

    def _geometry(self, q):
        R = _rotation(self._axis, np.cos(q[0]), np.sin(q[0]))
        r = R @ self._r0
        d = r - self._p
        l = np.sqrt((d * d).sum())
        return r, d, l

    def lengths(self, q) -> np.ndarray:
        """Actuator length, shape (1,) [m]."""
        q = _check_vector(f"{self.name} q", q, 1)
        return np.array([self._geometry(q)[2]])

    def jacobian(self, q) -> np.ndarray:
        """J = dl/dq = e . (r x n), shape (1, 1) [m]."""
        q = _check_vector(f"{self.name} q", q, 1)
        r, d, l = self._geometry(q)
        m = _cross_columns(r[:, None], (d / l)[:, None])[:, 0]
        return np.array([[(m * self._e).sum()]])

    def torques_from_forces(self, q, f) -> np.ndarray:
        """tau = J f."""
        f = _check_vector(f"{self.name} f", f, 1)
        return self.jacobian(q)[0] * f

    def forces_from_torques(self, q, tau) -> np.ndarray:
        """f = tau / J."""
        tau = _check_vector(f"{self.name} tau", tau, 1)
        return tau / self.jacobian(q)[0]

    def joint_velocities_from_actuator_velocities(self, q, ldot) -> np.ndarray:
        """qdot = ldot / J."""
        ldot = _check_vector(f"{self.name} ldot", ldot, 1)
        return ldot / self.jacobian(q)[0]

    def joint_positions_from_lengths(self, l, q_guess=None) -> np.ndarray:
        """Inverse position kinematics by Newton (l(q) is monotone here).

        Raises:
            ThorInputError: bad input, or ``l`` not reachable in the range.
        """
        l = _check_vector(f"{self.name} lengths", l, 1)
        starts = [] if q_guess is None else [
            _check_vector(f"{self.name} q_guess", q_guess, 1)]
        starts += [0.5 * (self.q_lower + self.q_upper), self.q_lower,
                   self.q_upper]
        for q0 in starts:
            q = _newton(self, l, np.array(q0, dtype=float))
            if q is not None and self.q_lower[0] - 0.1 <= q[0] <= (
                    self.q_upper[0] + 0.1):
                return q
        raise ThorInputError(
            f"{self.name}: actuator length {float(l[0])} m is unreachable "
            f"within the joint range")


def _newton(mech, l_target, q, tol=1e-12, max_iter=50, max_step=0.2):
    """Damped Newton on l(q) = l_target; None if it does not converge."""
    for _ in range(max_iter):
        res = mech.lengths(q) - l_target
        if np.max(np.abs(res)) < tol:
            return q
        if mech.num_dofs == 1:
            J = mech.jacobian(q)[0, 0]
            if abs(J) < 1e-9:
                return None
            dq = np.array([res[0] / J])
        else:
            J = mech.jacobian(q)
            a, b, c, d = J[0, 0], J[0, 1], J[1, 0], J[1, 1]
            det = a * d - b * c
            if abs(det) < 1e-12:
                return None
            dq = np.array([(d * res[0] - b * res[1]) / det,
                           (a * res[1] - c * res[0]) / det])
        step = float(np.max(np.abs(dq)))
        if step > max_step:
            dq *= max_step / step
        q = q - dq
    res = mech.lengths(q) - l_target
    return q if np.max(np.abs(res)) < 1e-10 else None


# ---------------------------------------------------------------------------
# All 12 leg actuators
# ---------------------------------------------------------------------------

def _rodrigues_parts(axis: str):
    """(A, K, B) with R(theta) = cos A + sin K + B about a unit axis k."""
    k = _unit(axis)
    B = np.outer(k, k)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]],
                  [-k[1], k[0], 0.0]])
    return np.eye(3) - B, K, B


class LegActuation:
    """All 12 leg SEAs, vectorised.  Slot i <-> ``conventions.LEG_JOINTS[i]``.

    ``jacobian`` is block diagonal: a 2x2 block per parallel pair (hip
    yaw-roll, ankle pitch-roll) and a 1x1 block per lever (hip pitch, knee
    pitch); actuator slot i shares its index with joint i.

    Fast float path: every actuator's lower-link point is written as
    ``r(q) = sum_{a,b} T_a(q_first) T_b(q_second) V_ab`` with
    ``T = [cos, sin, 1]`` and constant vectors ``V_ab`` (Rodrigues' formula
    for each coordinate-axis rotation), so ``r`` and ``dr/dq`` for all 12
    actuators come out of two batched matmuls; ``J_ij = n_i . dr_i/dq_j``.
    """

    num_actuators = 12

    def __init__(self, mechanisms: Sequence[ParallelMechanism |
                                            LeverMechanism]):
        self.mechanisms = tuple(mechanisms)
        self._memo = {}
        joints = tuple(j for m in self.mechanisms for j in m.joint_names)
        if joints != conventions.LEG_JOINTS:
            raise ThorInputError(
                "LegActuation mechanisms must cover conventions.LEG_JOINTS "
                f"in order; got {joints}")
        self.joint_names = joints
        self.actuator_names = tuple(
            a for m in self.mechanisms for a in m.actuator_names)
        self.q_lower = np.concatenate([m.q_lower for m in self.mechanisms])
        self.q_upper = np.concatenate([m.q_upper for m in self.mechanisms])
        self.slices = []
        n = self.num_actuators
        V = np.zeros((3, 3, n, 3))
        P = np.zeros((n, 3))
        i1 = np.zeros(n, dtype=int)
        i2 = np.zeros(n, dtype=int)
        pair_rows = []
        start = 0
        for m in self.mechanisms:
            s = slice(start, start + m.num_dofs)
            self.slices.append(s)
            if isinstance(m, ParallelMechanism):
                M1 = _rodrigues_parts(m.params.first_axis)
                M2 = _rodrigues_parts(m.params.second_axis)
                for k in range(2):
                    row = start + k
                    r0 = np.asarray(m.params.moment_arms[k], dtype=float)
                    P[row] = m.params.attachment_points[k]
                    for a in range(3):
                        for b in range(3):
                            V[a, b, row] = M1[a] @ (M2[b] @ r0)
                    i1[row], i2[row] = start, start + 1
                    pair_rows.append(row)
            else:
                M1 = _rodrigues_parts(m.params.axis)
                r0 = np.asarray(m.params.crank_point, dtype=float)
                P[start] = m.params.attachment_point
                for a in range(3):
                    # No second rotation: only the "1" coefficient (b = 2).
                    V[a, 2, start] = M1[a] @ r0
                i1[start] = i2[start] = start
            start += m.num_dofs
        # (n, 9, 3): V_ab for each actuator, ab flattened as 3 * a + b.
        self._Vm = np.ascontiguousarray(
            V.transpose(2, 0, 1, 3).reshape(n, 9, 3))
        self._P = P
        # trig vector t = [cos q (12), sin q (12), -sin q (12), 1, 0].
        one, zero = 3 * n, 3 * n + 1
        # T[k, 0] = [c, s, 1](q), T[k, 1] = d/dq = [-s, c, 0], shape (n, 2, 3).
        def trig_index(i):
            return np.stack([
                np.stack([i, n + i, np.full(n, one)], axis=1),
                np.stack([2 * n + i, i, np.full(n, zero)], axis=1)], axis=1)
        self._I1 = trig_index(i1)
        self._I2 = trig_index(i2)
        rows = np.arange(n)
        # Flat indices into a (12, 12) Jacobian.
        self._flat_a = rows * n + i1
        self._pair_rows = np.array(pair_rows)
        self._flat_b = self._pair_rows * n + i2[self._pair_rows]
        # Explicit 2x2 inverses: per pair block [[a, b], [c, d]] rows r0, r1.
        firsts = np.array([s.start for s in self.slices
                           if s.stop - s.start == 2])
        self._pa = firsts
        self._pb = firsts + 1
        self._lever = np.array([s.start for s in self.slices
                                if s.stop - s.start == 1])

    # -- hot path ----------------------------------------------------------
    def _q(self, q12, name="q12"):
        q = np.asarray(q12)
        if q.shape != (12,):
            raise ThorInputError(
                f"LegActuation {name} must have shape (12,), got {q.shape}")
        if q.dtype == object:
            return q
        if q.dtype != np.float64:
            q = _check_vector(f"LegActuation {name}", q, 12)
        elif not np.isfinite(q).all():
            raise ThorInputError(
                f"LegActuation {name} must be finite, got {q!r}")
        return q

    def _trig_of(self, q):
        n = self.num_actuators
        t = np.empty(3 * n + 2)
        np.cos(q, out=t[:n])
        np.sin(q, out=t[n:2 * n])
        np.negative(t[n:2 * n], out=t[2 * n:3 * n])
        t[3 * n] = 1.0
        t[3 * n + 1] = 0.0
        return t

    #: Evaluations remembered by :meth:`_eval` (the SEA chain evaluates the
    #: same two joint vectors, true and encoder-measured, 4-5 times per
    #: force-loop tick).
    MEMO_SIZE = 4

    def _eval(self, q, with_jacobian):
        """(l, J_first, J_second) for the 12 actuators (float q).

        The last :data:`MEMO_SIZE` results are remembered, keyed on the
        bytes of q; they are read-only (the public methods return copies
        or new arrays).
        """
        key = (q.tobytes(), with_jacobian)
        memo = self._memo
        hit = memo.get(key)
        if hit is not None:
            return hit
        result = self._eval_uncached(q, with_jacobian)
        for a in result:
            if a is not None:
                a.flags.writeable = False
        if len(memo) >= self.MEMO_SIZE:
            del memo[next(iter(memo))]       # the oldest entry
        memo[key] = result
        return result

    def _eval_uncached(self, q, with_jacobian):
        n = self.num_actuators
        t = self._trig_of(q)
        if not with_jacobian:
            T1 = t[self._I1[:, 0]]                        # (n, 3)
            T2 = t[self._I2[:, 0]]
            C = (T1[:, :, None] * T2[:, None, :]).reshape(n, 1, 9)
            d = np.matmul(C, self._Vm)[:, 0] - self._P    # r - p
            return np.sqrt((d * d).sum(axis=1)), None, None
        T1 = t[self._I1]                                  # (n, 2, 3)
        T2 = t[self._I2]
        # C[k, 2x + y, 3a + b] = T1[k, x, a] T2[k, y, b]
        C = (T1[:, :, None, :, None] * T2[:, None, :, None, :]).reshape(
            n, 4, 9)
        R = np.matmul(C, self._Vm)     # rows: r, dr/dq2, dr/dq1, (unused)
        d = R[:, 0]
        d -= self._P                   # d = r - p (in place)
        D = np.matmul(R, d[:, :, None])[:, :, 0]          # d . rows
        l = np.sqrt(D[:, 0])
        return l, D[:, 2] / l, D[:, 1] / l                # n . dr/dq

    def lengths(self, q12) -> np.ndarray:
        """Actuator lengths, shape (12,) [m]."""
        q = self._q(q12)
        if q.dtype == object:
            return np.concatenate([m.lengths(q[s]) for m, s in
                                   zip(self.mechanisms, self.slices)])
        return self._eval(q, False)[0].copy()

    def jacobian(self, q12) -> np.ndarray:
        """Block-diagonal J = dl/dq, shape (12, 12) [m]."""
        q = self._q(q12)
        if q.dtype == object:
            J = np.zeros((12, 12), dtype=object)
            for m, s in zip(self.mechanisms, self.slices):
                J[s, s] = m.jacobian(q[s])
            return J
        _, ja, jb = self._eval(q, True)
        J = np.zeros(144)
        J[self._flat_a] = ja
        J[self._flat_b] = jb[self._pair_rows]
        return J.reshape(12, 12)

    def lengths_and_jacobian(self, q12) -> tuple[np.ndarray, np.ndarray]:
        """(lengths, jacobian) from one evaluation."""
        q = self._q(q12)
        if q.dtype == object:
            return self.lengths(q), self.jacobian(q)
        l, ja, jb = self._eval(q, True)
        J = np.zeros(144)
        J[self._flat_a] = ja
        J[self._flat_b] = jb[self._pair_rows]
        return l.copy(), J.reshape(12, 12)

    def jacobian_blocks(self, q12) -> list[tuple[slice, np.ndarray]]:
        """[(slice, block)]: J[s, s] == block, one entry per mechanism.

        Blocks are views into one (12, 12) array.
        """
        J = self.jacobian(q12)
        return [(s, J[s, s]) for s in self.slices]

    def torques_from_forces(self, q12, f12) -> np.ndarray:
        """tau = J^T f (eq. 2.3), shape (12,) [N*m]."""
        f = self._q(f12, "f12")
        return self.jacobian(q12).T @ f

    def _solve_blocks(self, q12, x, transpose):
        """Solves J^T y = x (transpose) or J y = x, block by block.

        Explicit 2x2 / 1x1 inverses, so no np.linalg; object arrays
        (AutoDiffXd) go through the per-mechanism Jacobians.
        """
        q = self._q(q12)
        pa, pb, lv = self._pa, self._pb, self._lever
        if q.dtype == object:
            J = self.jacobian(q)
            a, b, c, d = J[pa, pa], J[pa, pb], J[pb, pa], J[pb, pb]
            j_lever = J[lv, lv]
            y = np.empty(12, dtype=object)
        else:
            _, ja, jb = self._eval(q, True)
            # Pair block rows (pa, pb), cols (pa, pb): [[a, b], [c, d]].
            a, b, c, d = ja[pa], jb[pa], ja[pb], jb[pb]
            j_lever = ja[lv]
            y = np.empty(12, dtype=np.result_type(x.dtype, float))
        if transpose:
            b, c = c, b
        det = a * d - b * c
        y[pa] = (d * x[pa] - b * x[pb]) / det
        y[pb] = (a * x[pb] - c * x[pa]) / det
        y[lv] = x[lv] / j_lever
        return y

    def forces_from_torques(self, q12, tau12) -> np.ndarray:
        """f = J^-T tau (eq. 2.9), explicit per-block inverses [N]."""
        return self._solve_blocks(q12, self._q(tau12, "tau12"), True)

    def joint_velocities_from_actuator_velocities(self, q12,
                                                  ldot12) -> np.ndarray:
        """qdot = J^-1 ldot (eq. 2.8) [rad/s]."""
        return self._solve_blocks(q12, self._q(ldot12, "ldot12"), False)

    def joint_positions_from_lengths(self, l12, q_guess=None) -> np.ndarray:
        """Inverse position kinematics per mechanism (float only).

        Raises:
            ThorInputError: bad input or unreachable lengths (the message
            names the mechanism).
        """
        l = _check_vector("LegActuation l12", l12, 12)
        g = None if q_guess is None else _check_vector(
            "LegActuation q_guess", q_guess, 12)
        return np.concatenate([
            m.joint_positions_from_lengths(
                l[s], None if g is None else g[s])
            for m, s in zip(self.mechanisms, self.slices)])

    def torque_capacity(self, q12, f_max=ACTUATOR_MAX_FORCE_N):
        """(tau_min, tau_max), each (12,): extremes of J^T f over the box.

        The box is |f_i| <= f_max[i] (scalar or (12,)); each joint torque
        is linear in f, so its extremes are at vertices:
        tau_max_j = sum_i |J_ij| f_max_i, tau_min = -tau_max.
        """
        fm = np.broadcast_to(np.asarray(f_max, dtype=float), (12,))
        if not np.all(np.isfinite(fm)) or np.any(fm < 0):
            raise ThorInputError(
                f"f_max must be finite and >= 0, got {f_max!r}")
        tau_max = np.abs(self.jacobian(q12)).T @ fm
        return -tau_max, tau_max


def make_leg_actuation() -> LegActuation:
    """THOR's 12 leg actuators with the default geometry (both legs)."""
    left = [ParallelMechanism(LEFT_HIP_PARAMS),
            LeverMechanism(LEFT_HIP_PITCH_PARAMS),
            LeverMechanism(LEFT_KNEE_PITCH_PARAMS),
            ParallelMechanism(LEFT_ANKLE_PARAMS)]
    right = [type(m)(m.params.mirrored()) for m in left]
    return LegActuation(left + right)


def range_grid(q_lower, q_upper, n: int = 15) -> np.ndarray:
    """Regular grid over a 1- or 2-D joint range, shape (n**dim, dim)."""
    axes = [np.linspace(a, b, n) for a, b in zip(q_lower, q_upper)]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def mechanism_capacity_over_range(mech, f_max=ACTUATOR_MAX_FORCE_N,
                                  n: int = 15) -> np.ndarray:
    """Per-joint peak torque f_max * sum_i |J_ij| at each grid point.

    Returns shape (n**dof, dof) [N*m]; its column min/max are the
    Table 2.1-style capacity ranges.
    """
    grid = range_grid(mech.q_lower, mech.q_upper, n)
    return np.array([f_max * np.abs(mech.jacobian(q)).sum(axis=0)
                     for q in grid])


@functools.lru_cache(maxsize=None)
def _effort_limits() -> tuple[tuple[str, float], ...]:
    act = make_leg_actuation()
    out = []
    for m in act.mechanisms:
        cap = mechanism_capacity_over_range(m)
        for j, name in enumerate(m.joint_names):
            out.append((name, float(cap[:, j].max())))
    return tuple(out)


def joint_effort_limits() -> dict[str, float]:
    """Peak |tau| capacity over the joint range per leg joint [N*m].

    ``max over a 15-point-per-axis range grid of ACTUATOR_MAX_FORCE_N *
    sum_i |J_ij|`` (all actuators at peak force, signs chosen to add up).
    """
    return dict(_effort_limits())
