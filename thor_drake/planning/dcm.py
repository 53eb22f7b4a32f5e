"""Time-varying DCM planning and tracking (dissertation Ch. 4, Sec. 3.5.1).

Pure numpy/scipy; no Drake import.  The Drake wrappers are in
:mod:`thor_drake.planning.dcm_systems`.

Planning (:func:`plan_dcm`), on a uniform grid of period ``dt`` (5 ms):

1. eCMP: piecewise cubic polynomials (zero velocity at every break) that
   stay in the base of support: in double support to the centre of the new
   support foot, in single support to the toe-off point
   (``toe_off_offset_m`` ahead of the ankle, inside the sole); optional
   horizontal-moment offset (eq. 4.14).  The final double support ends at
   the centre of the final stance.
2. CoM height: starts ``com_height_m`` above the initial feet; each single
   support moves it by a quintic (zero end velocity and acceleration) to
   ``single_support_com_height_m`` above the support foot; double support
   holds it.  alpha(t) = sqrt((zdd + g) / (z - z_ecmp)) (eq. 4.15).
3. omega: reverse-time RK2 (Heun) of eq. 4.16 from omega_f = alpha(t_f),
   its step equations solved at once by Newton's method (each correction
   an affine scan as in 4.), to the sequential recursion's rounding;
   omega_dot = omega^2 - alpha^2 (eq. 4.15), so omega^2 - omega_dot =
   alpha^2 exactly on the grid.  Checks omega > rho and omega^2 - omega_dot
   > beta (eq. 4.13 discussion) and names the first failing time.
4. VRP (eq. 4.11); DCM by reverse-time RK2 (Heun) of eq. 4.17 from xi_f =
   the final VRP (the DCM at rest above the final stance centre).  The
   linear RK2 step is an affine map xi_k = P_k xi_{k+1} + q_k, evaluated
   for all steps at once (cumulative products, in chunks).
5. MPC over the first ``mpc_window_s`` (eqs. 4.18-4.19), one Cholesky
   factorisation shared by the x, y, z axes (the matrix depends on omega
   only), from the current DCM and its velocity from eq. 4.10 at the
   current VRP.
6. CoM by forward RK2 of eq. 4.7 from the initial CoM.

Tracking (Sec. 3.5.1): :func:`vrp_command` (eq. 3.19, with the denominator
omega - omega_dot/omega that Sec. 4.5.4 prints garbled) and
:func:`momentum_rate_desired` (eq. 3.20, Drake [angular; linear] order).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from thor_drake.errors import ThorInputError
from thor_drake.planning.footsteps import SOLE_CENTER_X_M, FootstepPlan

GRAVITY = 9.81
#: THOR's mass (Sec. 1.1: 60 kg); used for eq. 4.14 and contact forces.
THOR_MASS_KG = 60.0


class InfeasiblePlanError(ThorInputError):
    """The plan violates omega > rho or omega^2 - omega_dot > beta."""


@dataclass
class DcmPlannerConfig:
    """Settings of the time-varying DCM planner.

    Args:
        dt_s: sample period (s); None uses the plan's ``dt_s`` (default
            0.005 s, Sec. 4.6).  The grid is uniform: the horizon is split
            into round(T / dt_s) equal steps.
        toe_off_offset_m: toe-off point ahead of the ankle along the foot's
            x axis (m).  0.08 m is 4.5 cm ahead of the sole centre and 8 cm
            short of the toe (+0.16 m), so the eCMP stays inside the sole.
        rho: lower bound on omega (rad/s), Sec. 4.4 ("small positive").
        beta: lower bound on omega^2 - omega_dot (1/s^2), Sec. 4.4.
        mpc_window_s: MPC preview window (s), Sec. 4.5.3 (0.5 s; N = 100
            steps at 5 ms).  0 disables the MPC (reverse-time plan only).
        mpc_q: VRP error weight, Q = mpc_q * I (Sec. 4.5.3: I).
        mpc_r: DCM acceleration weight, R = mpc_r * I (1e-4 I).
        mpc_f: final DCM state weight, F = mpc_f * S_N (1e6 S_N; S_N
            selects the final position and velocity errors).
        constant_omega: use omega = sqrt(g / com_height_m), omega_dot = 0
            (the time-invariant DCM of eq. 4.2) instead of eq. 4.16.
        gravity: m/s^2.
        mass_kg: total mass for eq. 4.14 and contact forces (kg).
    """
    dt_s: float | None = None
    toe_off_offset_m: float = 0.08
    rho: float = 0.1
    beta: float = 0.1
    mpc_window_s: float = 0.5
    mpc_q: float = 1.0
    mpc_r: float = 1e-4
    mpc_f: float = 1e6
    constant_omega: bool = False
    gravity: float = GRAVITY
    mass_kg: float = THOR_MASS_KG


# ---------------------------------------------------------------------------
# Piecewise polynomials with zero end derivatives
# ---------------------------------------------------------------------------
@dataclass
class PiecewiseBlend:
    """p(t) = start_i + (end_i - start_i) * h((t - b_i) / T_i) on
    [b_i, b_{i+1}], with h the cubic 3s^2 - 2s^3 or the quintic
    10s^3 - 15s^4 + 6s^5 (zero velocity, and for the quintic zero
    acceleration, at both ends).  Constant outside the breaks."""
    breaks: np.ndarray      # (P + 1,)
    start: np.ndarray       # (P, d)
    end: np.ndarray         # (P, d)
    degree: int             # 3 or 5

    def eval(self, t):
        """Value and first two time derivatives at the times ``t``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        i = self.segment(t)
        b = self.breaks
        T = (b[1:] - b[:-1])[i]
        s = np.minimum(np.maximum((t - b[:-1][i]) / T, 0.0), 1.0)
        inside = (t >= b[0]) & (t <= b[-1])
        v, vd, vdd = self.blend(s, T, lambda a: a.T[:, i], inside)
        return v.T, vd.T, vdd.T

    def segment(self, t: np.ndarray) -> np.ndarray:
        """Index of the piece holding each time (clamped to the pieces)."""
        i = np.searchsorted(self.breaks, t, side="right") - 1
        return np.minimum(np.maximum(i, 0, out=i), len(self.breaks) - 2,
                          out=i)

    def blend(self, s, T, take, inside=None, derivatives: bool = True):
        """The blend at local coordinates ``s`` (clamped to [0, 1]) of
        pieces of length ``T``, as (d, n) arrays (time along the last
        axis): ``take(a)`` turns a (P, d) per-piece array into the (d, n)
        per-sample one.  The derivatives are zero where ``inside`` is
        False (outside the breaks); without ``derivatives`` they are not
        computed (None)."""
        d = take(self.end - self.start)
        if self.degree == 3:
            h = s * s * (3.0 - 2.0 * s)
        else:
            s2 = s * s
            h = s2 * s * (10.0 - 15.0 * s + 6.0 * s2)
        value = take(self.start) + h * d
        if not derivatives:
            return value, None, None
        if self.degree == 3:
            hd = 6.0 * s * (1.0 - s) / T
            hdd = (6.0 - 12.0 * s) / (T * T)
        else:
            oms = 1.0 - s
            hd = 30.0 * s2 * oms ** 2 / T
            hdd = 60.0 * s * oms * (1.0 - 2.0 * s) / (T * T)
        if inside is not None and not inside.all():
            inside = inside.astype(float)
            hd = hd * inside
            hdd = hdd * inside
        return value, hd * d, hdd * d


def ecmp_plan(plan: FootstepPlan, toe_off_offset_m: float = 0.08,
              initial_ecmp=None) -> PiecewiseBlend:
    """The eCMP (= ZMP) plan of Sec. 4.5.1 as piecewise cubics (3-D).

    It starts at ``initial_ecmp`` if given (a replan in the middle of a
    walk: where the eCMP was, the stance sole's toe point at the end of
    its single support), else at the centre of the initial stance (a
    walk from standing)."""
    return _blends(plan, toe_off_offset_m, initial_ecmp)[0]


def com_height_plan(plan: FootstepPlan) -> PiecewiseBlend:
    """The nominal CoM height of Sec. 4.6 as piecewise quintics (1-D)."""
    return _blends(plan, 0.0)[1]


def _blends(plan: FootstepPlan, toe_off_offset_m: float, initial_ecmp=None
            ) -> tuple[PiecewiseBlend, PiecewiseBlend]:
    """The eCMP and CoM-height blends from one pass over the phases (they
    share the breaks: the phase starts and the plan's end).  The foot
    points are :func:`~thor_drake.planning.footsteps.foot_point`,
    ``sole_center`` and ``stance_center`` in plain floats."""
    def point(pose, x):
        px, py, pz, yaw = pose.tolist()
        return (px + math.cos(yaw) * x, py + math.sin(yaw) * x, pz)

    def centre(left, right):
        a, b = point(left, SOLE_CENTER_X_M), point(right, SOLE_CENTER_X_M)
        return (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]),
                0.5 * (a[2] + b[2]))

    p = (centre(plan.initial_left_foot, plan.initial_right_foot)
         if initial_ecmp is None
         else tuple(float(v) for v in np.asarray(initial_ecmp).reshape(3)))
    z = 0.5 * (float(plan.initial_left_foot[2])
               + float(plan.initial_right_foot[2])) + plan.com_height_m
    breaks, starts, ends, z_starts, z_ends = [], [], [], [], []
    for ph in plan.phases():
        if ph.kind == "double":
            target = (centre(ph.left, ph.right) if ph.next_support == "both"
                      else point(ph.foot_pose(ph.next_support),
                                 SOLE_CENTER_X_M))
            z_target = z
        else:
            support = ph.foot_pose(ph.support)
            target = point(support, toe_off_offset_m)
            z_target = float(support[2]) + plan.single_support_com_height_m
        breaks.append(ph.t_start)
        starts.append(p)
        ends.append(target)
        z_starts.append(z)
        z_ends.append(z_target)
        p, z = target, z_target
    breaks.append(plan.duration_s)
    breaks = np.array(breaks)
    return (PiecewiseBlend(breaks, np.array(starts), np.array(ends), 3),
            PiecewiseBlend(breaks, np.array(z_starts)[:, None],
                           np.array(z_ends)[:, None], 5))


# ---------------------------------------------------------------------------
# The plan
# ---------------------------------------------------------------------------
@dataclass
class DcmTrajectory:
    """A DCM plan sampled on ``t`` (all spatial arrays K x 3).

    ``dcm``, ``dcm_dot`` and ``vrp`` are the final reference (MPC over the
    first ``mpc_steps`` steps, reverse-time plan after it);
    ``dcm_reverse``, ``dcm_dot_reverse``, ``vrp_nominal`` and
    ``ecmp_nominal`` are the reverse-time plan alone; ``ecmp`` is the
    final VRP through eq. 4.11 (the nominal eCMP after the MPC window).
    ``com``/``com_dot`` come from forward integration of eq. 4.7;
    ``com_height_nominal`` (K x 3: z, zd, zdd) is the planned height.
    :func:`plan_dcm` fills the K x 3 arrays with transposes of its
    3 x K work arrays (Fortran-ordered views).
    """
    t: np.ndarray
    ecmp: np.ndarray
    vrp: np.ndarray
    omega: np.ndarray
    omega_dot: np.ndarray
    dcm: np.ndarray
    dcm_dot: np.ndarray
    com: np.ndarray
    com_dot: np.ndarray
    alpha: np.ndarray
    com_height_nominal: np.ndarray
    vrp_nominal: np.ndarray
    dcm_reverse: np.ndarray
    dcm_dot_reverse: np.ndarray
    mpc_steps: int
    dt: float
    ecmp_nominal: np.ndarray | None = None
    gravity: float = GRAVITY
    mass_kg: float = THOR_MASS_KG
    constant_omega: bool = False
    extras: dict = field(default_factory=dict)

    @property
    def horizon_s(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def drift_rate(self) -> np.ndarray:
        """omega - omega_dot / omega, the DCM pole of eq. 4.10."""
        return self.omega - self.omega_dot / self.omega

    def contact_force(self) -> np.ndarray:
        """Net contact force m (omega^2 - omega_dot)(x - r_ecmp) of the
        planned CoM (eq. 4.12), N (K x 3)."""
        lam = self.omega ** 2 - self.omega_dot
        return self.mass_kg * lam[:, None] * (self.com - self.ecmp)

    def arrays(self) -> dict:
        """The arrays written to the npz file."""
        return {k: getattr(self, k) for k in (
            "t", "ecmp", "vrp", "omega", "omega_dot", "dcm", "dcm_dot",
            "com", "com_dot")}

    def sample(self, t: float) -> dict:
        """Linear interpolation of the reference at time ``t`` (clamped to
        the plan's interval)."""
        tt = self.t
        x = (float(t) - tt[0]) / self.dt
        k = int(min(max(math.floor(x), 0), len(tt) - 2))
        s = min(max(x - k, 0.0), 1.0)

        def lerp(a):
            return (1.0 - s) * a[k] + s * a[k + 1]
        return {"dcm": lerp(self.dcm), "dcm_dot": lerp(self.dcm_dot),
                "vrp": lerp(self.vrp), "ecmp": lerp(self.ecmp),
                "omega": float(lerp(self.omega)),
                "omega_dot": float(lerp(self.omega_dot)),
                "com": lerp(self.com), "com_dot": lerp(self.com_dot)}


def plan_dcm(plan: FootstepPlan, config: DcmPlannerConfig | None = None, *,
             start_time: float = 0.0, initial_dcm=None, initial_vrp=None,
             initial_com=None, initial_com_velocity=None,
             horizontal_moment=None, initial_ecmp=None) -> DcmTrajectory:
    """Plans the time-varying DCM over [start_time, end of plan].

    Args:
        plan: the footstep plan.
        config: planner settings (defaults: :class:`DcmPlannerConfig`).
        start_time: planning start (s), e.g. a double-support onset when
            replanning.
        initial_dcm: current DCM (m); default from the initial CoM state
            by eq. 4.6 with the planned omega at ``start_time``.
        initial_vrp: VRP used for the initial DCM velocity (eq. 4.10);
            default the planned VRP at ``start_time``.
        initial_com, initial_com_velocity: start of the forward CoM
            integration; default the plan's initial CoM state when
            start_time is 0, else the nominal CoM from a first pass.
        initial_ecmp: where the eCMP plan starts (m, 3-D); default the
            centre of the initial stance (:func:`ecmp_plan`).
        horizontal_moment: optional desired moments about the CoM
            [tau_x, tau_y] (N m), shape (2,) or (K, 2), shifting the eCMP
            away from the ZMP (eq. 4.14).

    Raises:
        InfeasiblePlanError: omega <= rho or omega^2 - omega_dot <= beta
            somewhere; the message names the time.
        ThorInputError: bad settings.
    """
    cfg = config or DcmPlannerConfig()
    g = float(cfg.gravity)
    dt_nom = float(cfg.dt_s if cfg.dt_s is not None else plan.dt_s)
    if not dt_nom > 0:
        raise ThorInputError(f"dt_s must be > 0, got {dt_nom}")
    if cfg.mpc_window_s < 0:
        raise ThorInputError("mpc_window_s must be >= 0")
    if min(cfg.mpc_q, cfg.mpc_f) < 0 or not cfg.mpc_r > 0:
        raise ThorInputError("need mpc_q >= 0, mpc_f >= 0, mpc_r > 0")
    t_f = plan.duration_s
    t0 = float(start_time)
    if not 0.0 <= t0 < t_f:
        raise ThorInputError(
            f"start_time {t0} s is outside the plan [0, {t_f}) s")
    K = max(1, int(round((t_f - t0) / dt_nom)))
    t = t0 + (t_f - t0) * np.arange(K + 1) / K
    h = (t_f - t0) / K

    # Spatial arrays are (3, K + 1) here, time along the last axis (fast
    # broadcasting of the per-sample scalars); the plan holds their
    # transposes.
    # 1. eCMP (Sec. 4.5.1) and CoM height (Sec. 4.6): one pass over the
    # phases, one piece lookup for both (they share the breaks), the
    # per-piece rows spread over the samples by np.repeat (t is sorted).
    ecmp_blend, height_blend = _blends(plan, cfg.toe_off_offset_m,
                                       initial_ecmp)
    b = ecmp_blend.breaks
    # Samples per piece: piece m holds t_k for k in [c_m, c_{m+1}), c_m =
    # #{t_k < b_m} for the inner breaks, c_0 = 0, c_P = K + 1 (the same
    # as counting segment(t), with P + 1 searches instead of K + 1).
    c = np.searchsorted(t, b, side="left")
    c[0], c[-1] = 0, K + 1
    counts = c[1:] - c[:-1]
    if counts.min() >= 0:
        def take(x):
            return np.repeat(x.T, counts, axis=-1)
    else:                                  # breaks out of order: index
        piece = ecmp_blend.segment(t)

        def take(x):
            return x.T[:, piece]
    T = take(b[1:] - b[:-1])
    s = np.minimum(np.maximum((t - take(b[:-1])) / T, 0.0), 1.0)
    inside = None if t[0] >= b[0] and t[-1] <= b[-1] else (
        (t >= b[0]) & (t <= b[-1]))
    ecmp = ecmp_blend.blend(s, T, take, derivatives=False)[0]
    z, zd, zdd = (x[0] for x in height_blend.blend(s, T, take, inside))
    if horizontal_moment is not None:
        tau = np.broadcast_to(np.asarray(horizontal_moment, float), (K + 1, 2))
        scale = 1.0 / (cfg.mass_kg * (g + zdd))          # (eq. 4.14)
        ecmp[0] += scale * tau[:, 1]
        ecmp[1] -= scale * tau[:, 0]
    dz = z - ecmp[2]
    if dz.min() <= 0.0:
        k = np.nonzero(dz <= 0.0)[0][0]
        raise InfeasiblePlanError(
            f"{plan.source}: CoM is not above the eCMP at t = {t[k]:.3f} s "
            f"(z_com - z_ecmp = {dz[k]:.3f} m)")
    alpha2 = (zdd + g) / dz                                # (eq. 4.15)
    if alpha2.min() <= cfg.beta:
        k = np.nonzero(alpha2 <= cfg.beta)[0][0]
        raise InfeasiblePlanError(
            f"{plan.source}: omega^2 - omega_dot = {alpha2[k]:.4g} <= beta "
            f"= {cfg.beta:g} at t = {t[k]:.3f} s (zdd_com = {zdd[k]:.3f} "
            "m/s^2)")
    alpha = np.sqrt(alpha2)

    # 2. omega (eqs. 4.15, 4.16).
    if cfg.constant_omega:
        w0 = math.sqrt(g / plan.com_height_m)
        omega = np.full(K + 1, w0)
        omega_dot = np.zeros(K + 1)
    else:
        omega = reverse_rk2_omega(alpha2, h, alpha[-1], guess=alpha)
        omega_dot = omega * omega - alpha2                 # (eq. 4.15)
    if omega.min() <= cfg.rho:
        k = np.nonzero(omega <= cfg.rho)[0][0]
        raise InfeasiblePlanError(
            f"{plan.source}: omega = {omega[k]:.4g} rad/s <= rho = "
            f"{cfg.rho:g} at t = {t[k]:.3f} s")
    lam = omega * omega - omega_dot                        # = alpha^2
    if lam.min() <= cfg.beta:
        k = np.nonzero(lam <= cfg.beta)[0][0]
        raise InfeasiblePlanError(
            f"{plan.source}: omega^2 - omega_dot = {lam[k]:.4g} <= beta = "
            f"{cfg.beta:g} at t = {t[k]:.3f} s")

    # 3. VRP (eq. 4.11) and reverse-time DCM (eq. 4.17).
    g_lam = g / lam
    vrp = ecmp.copy()
    vrp[2] += g_lam                                        # (eq. 4.11)
    a = omega - omega_dot / omega                          # (eq. 4.10)
    xi_rev = _reverse_rk2_dcm(a, vrp, h, vrp[:, -1])
    xi_dot_rev = a * (xi_rev - vrp)                        # (eq. 4.10)

    # 4. MPC over the preview window (eqs. 4.18, 4.19).
    plan_com0 = (plan.initial_com_position()
                 if initial_com is None and t0 == 0.0 else None)
    if initial_dcm is None:
        if plan_com0 is not None:
            x0 = plan_com0
            v0 = plan.initial_com_velocity
        elif initial_com is not None:
            x0 = np.asarray(initial_com, float)
            v0 = (np.zeros(3) if initial_com_velocity is None
                  else np.asarray(initial_com_velocity, float))
        else:
            x0, v0 = None, None
        xi0 = (xi_rev[:, 0].copy() if x0 is None
               else x0 + v0 / omega[0])                    # (eq. 4.6)
    else:
        xi0 = np.asarray(initial_dcm, dtype=float).reshape(3)
    r0 = vrp[:, 0] if initial_vrp is None else np.asarray(initial_vrp,
                                                          float)
    N = min(K, int(round(cfg.mpc_window_s / h)))
    dcm, dcm_dot, vrp_out = xi_rev.copy(), xi_dot_rev.copy(), vrp.copy()
    if N > 0:
        xi_dot0 = a[0] * (xi0 - r0)                        # (eq. 4.10)
        xm, xdm, ym = dcm_mpc(xi0, xi_dot0, omega[:N + 1], omega_dot[:N + 1],
                              vrp[:, :N + 1].T, xi_rev[:, :N + 1].T,
                              xi_dot_rev[:, :N + 1].T, h, q=cfg.mpc_q,
                              r=cfg.mpc_r, f=cfg.mpc_f, lam=lam[:N + 1])
        dcm[:, :N + 1], dcm_dot[:, :N + 1], vrp_out[:, :N + 1] = \
            xm.T, xdm.T, ym.T

    # 5. CoM by forward integration of eq. 4.7.
    if initial_com is not None:
        x0 = np.asarray(initial_com, float)
    elif plan_com0 is not None:
        x0 = plan_com0
    else:
        x0 = dcm[:, 0] - (np.zeros(3) if initial_com_velocity is None else
                          np.asarray(initial_com_velocity, float)) / omega[0]
    com = _forward_rk2_com(omega, dcm, h, x0)
    com_dot = omega * (dcm - com)                          # (eq. 4.7)

    # Inside the MPC window the stored eCMP is the MPC's VRP through
    # eq. 4.11, so that eCMP, VRP and DCM of the plan agree everywhere.
    ecmp_out = vrp_out.copy()
    ecmp_out[2] -= g_lam                                   # (eq. 4.11)
    return DcmTrajectory(
        t=t, ecmp=ecmp_out.T, vrp=vrp_out.T, omega=omega,
        omega_dot=omega_dot, dcm=dcm.T, dcm_dot=dcm_dot.T, com=com.T,
        com_dot=com_dot.T, alpha=alpha,
        com_height_nominal=np.vstack((z, zd, zdd)).T, vrp_nominal=vrp.T,
        dcm_reverse=xi_rev.T, dcm_dot_reverse=xi_dot_rev.T, mpc_steps=N,
        dt=h, ecmp_nominal=ecmp.T,
        gravity=g, mass_kg=cfg.mass_kg, constant_omega=cfg.constant_omega)


# ---------------------------------------------------------------------------
# Integrators
# ---------------------------------------------------------------------------
def reverse_rk2_omega(alpha2: np.ndarray, h: float, omega_f: float,
                      guess: np.ndarray | None = None) -> np.ndarray:
    """Reverse-time RK2 (Heun) of eq. 4.16 on a uniform grid.

    d(omega)/d(t_r) = alpha^2(t_r) - omega^2 with omega(t_f) = omega_f,
    i.e. one step from t_{k+1} back to t_k, omega_k = phi_k(omega_{k+1}):
    f1 = omega_{k+1}^2 - alpha_{k+1}^2, w~ = omega_{k+1} - h f1,
    f2 = w~^2 - alpha_k^2, omega_k = omega_{k+1} - h (f1 + f2) / 2.

    The K steps are solved at once, as the system omega_k =
    phi_k(omega_{k+1}), by Newton's method from ``guess`` (default
    alpha = sqrt(alpha2)): the correction d solves the linear recursion
    d_k = phi_k' d_{k+1} + (phi_k(omega_{k+1}) - omega_k), d_K = 0, a
    vectorised product-and-sum scan.  The error squares each iteration
    (|phi''| <= 2 h (1 + h omega)), so the next residual is below
    h (1 + h omega) |d|^2; the iteration stops when that is below the
    rounding of one step (eps omega): the result is then the sequential
    recursion's to rounding (1e-14 rad/s on the Sec. 4.6 plans, 3 to 4
    iterations from alpha).  The step-by-step loop
    (:func:`_reverse_rk2_omega_loop`) is the fallback if a slope phi' is
    not positive (an iterate far from the solution: near it phi' =
    (1 - h omega)^2 + (h omega)^2) or Newton does not settle in 12
    iterations.
    """
    a2 = np.asarray(alpha2, dtype=float)
    n = len(a2) - 1
    if n < 2:
        return _reverse_rk2_omega_loop(a2, h, omega_f)
    a_next, a_cur = a2[1:], a2[:-1]
    hh, mh = 0.5 * h, -h
    w = (np.sqrt(np.maximum(a2, 0.0)) if guess is None
         else np.array(guess, dtype=float))
    w[-1] = omega_f
    wn, wk, wk_rev = w[1:], w[:-1], w[-2::-1]
    eps = np.finfo(float).eps
    w_max = float(w.max())               # omega stays within ~5% of it
    for _ in range(12):
        # f1 = wn^2 - a_next, w~ = wn - h f1; the residual phi_k(wn) - w_k
        # with phi_k(wn) = wn - h/2 (f1 + w~^2 - a_cur), and the slope
        # phi_k'(wn) = 1 - h (wn + w~ (1 - 2 h wn)); in place.
        f1 = wn * wn
        f1 -= a_next                                       # (eq. 4.16)
        wt = f1 * mh
        wt += wn
        res = wt * wt
        res += f1
        res -= a_cur
        res *= -hh
        res += wn
        res -= wk
        slope = wn * (-2.0 * h)
        slope += 1.0
        slope *= wt
        slope += wn
        slope *= mh
        slope += 1.0
        lo, hi = float(slope.min()), float(slope.max())
        if not lo > 0.0:
            break
        if n * max(-math.log(lo), math.log(hi)) < 230.0:
            # d (reversed) = G * cumsum(res / G), G the running product of
            # the slopes from the end (in [1e-100, 1e100]: one chunk).
            G = np.multiply.accumulate(slope[::-1])
            d = res[::-1] / G
            np.add.accumulate(d, out=d)
            d *= G
            wk_rev += d
        else:
            d = _affine_scan(slope, res, None, reverse=True)[:-1]
            wk += d
        dmax = max(float(d.max()), -float(d.min()))
        if h * (1.0 + h * w_max) * dmax * dmax <= eps * w_max:
            return w
        if not math.isfinite(dmax):
            break
    return _reverse_rk2_omega_loop(a2, h, omega_f)


def _reverse_rk2_omega_loop(alpha2: np.ndarray, h: float, omega_f: float
                            ) -> np.ndarray:
    """:func:`reverse_rk2_omega` step by step (scalar floats)."""
    a2 = np.asarray(alpha2, dtype=float).tolist()
    n = len(a2)
    w = [0.0] * n
    wk = float(omega_f)
    w[-1] = wk
    hh = 0.5 * h
    for k in range(n - 2, -1, -1):
        f1 = wk * wk - a2[k + 1]                           # (eq. 4.16)
        wt = wk - h * f1
        wk = wk - hh * (f1 + wt * wt - a2[k])
        w[k] = wk
    return np.array(w)


def reverse_rk2_dcm(a: np.ndarray, r: np.ndarray, h: float, xi_f
                    ) -> np.ndarray:
    """Reverse-time RK2 (Heun) of eq. 4.17: xi_dot = a (xi - r).

    The step from t_{k+1} back to t_k is affine, xi_k = P_k xi_{k+1} + q_k:
    P_k = 1 - h (a_k + a_{k+1}) / 2 + h^2 a_k a_{k+1} / 2,
    q_k = h (a_{k+1} r_{k+1} (1 - h a_k) + a_k r_k) / 2,
    identical to f1 = a_{k+1}(xi_{k+1} - r_{k+1}), xi~ = xi_{k+1} - h f1,
    f2 = a_k (xi~ - r_k), xi_k = xi_{k+1} - h (f1 + f2) / 2.
    ``r`` is (K + 1, 3); so is the result.
    """
    return _reverse_rk2_dcm(a, np.asarray(r, float).T, h, xi_f).T


def _reverse_rk2_dcm(a, r, h, xi_f):
    """:func:`reverse_rk2_dcm` on (3, K + 1) arrays."""
    a0, a1 = a[:-1], a[1:]
    P = 1.0 - 0.5 * h * (a0 + a1) + 0.5 * h * h * a0 * a1
    q = 0.5 * h * ((a1 * (1.0 - h * a0)) * r[:, 1:] + a0 * r[:, :-1])
    return _affine_scan(P, q, np.asarray(xi_f, float), reverse=True)


def forward_rk2_com(omega: np.ndarray, xi: np.ndarray, h: float, x0
                    ) -> np.ndarray:
    """Forward RK2 (Heun) of eq. 4.7, x_dot = omega (xi - x), as the affine
    map x_{k+1} = P_k x_k + q_k.  ``xi`` is (K + 1, 3); so is the
    result."""
    return _forward_rk2_com(omega, np.asarray(xi, float).T, h, x0).T


def _forward_rk2_com(omega, xi, h, x0):
    """:func:`forward_rk2_com` on (3, K + 1) arrays."""
    w0, w1 = omega[:-1], omega[1:]
    P = 1.0 - 0.5 * h * w0 - 0.5 * h * w1 * (1.0 - h * w0)
    q = 0.5 * h * ((w0 * (1.0 - h * w1)) * xi[:, :-1] + w1 * xi[:, 1:])
    return _affine_scan(P, q, np.asarray(x0, float))


def _affine_scan(P: np.ndarray, q: np.ndarray, x0, reverse: bool = False
                 ) -> np.ndarray:
    """x_{k+1} = P_k x_k + q_k for k = 0..n-1, the step index along q's
    last axis (q (n,) or (d, n); the result (n + 1,) or (d, n + 1)).  With
    ``reverse`` the recursion runs from the end: x_k = P_k x_{k+1} + q_k,
    x_n = x0.  ``x0`` None is zero.

    Within a chunk, x_{j+1} = G_j (x_0 + sum_{i<=j} q_i / G_i) with
    G_j = prod_{i<=j} P_i.  The terms grow along the sum (|P| < 1), so the
    cumulative sum loses no precision; chunks are sized so that |G| stays
    above 1e-100.  Falls back to a loop if some P_k is not positive.
    """
    n = len(P)
    full = np.empty(q.shape[:-1] + (n + 1,))
    if n == 0:
        full[..., 0] = 0.0 if x0 is None else x0
        return full
    p_min, p_max = float(P.min()), float(P.max())
    if reverse:
        P, q = P[::-1], q[..., ::-1]
    if p_min > 0 and n * max(-math.log(p_min), math.log(p_max)) < 230.0:
        # One chunk (the usual case); contiguous temporaries.
        G = np.multiply.accumulate(P)
        y = q / G
        np.add.accumulate(y, axis=-1, out=y)
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float)
            y += x0[..., None] if x0.ndim else x0
        y *= G
        if reverse:
            full[..., -1] = 0.0 if x0 is None else x0
            full[..., -2::-1] = y
        else:
            full[..., 0] = 0.0 if x0 is None else x0
            full[..., 1:] = y
        return full
    out = full[..., ::-1] if reverse else full
    out[..., 0] = 0.0 if x0 is None else x0
    if not p_min > 0:
        for k in range(n):
            out[..., k + 1] = P[k] * out[..., k] + q[..., k]
        return full
    worst = max(-math.log(p_min), math.log(p_max))
    chunk = max(16, int(230.0 / worst))
    x = None if x0 is None else out[..., 0:1]
    for s in range(0, n, chunk):
        e = min(n, s + chunk)
        G = np.multiply.accumulate(P[s:e])
        y = np.add.accumulate(q[..., s:e] / G, axis=-1)
        if x is not None:
            y += x
        y *= G
        out[..., s + 1:e + 1] = y
        x = out[..., e:e + 1]
    return full


# ---------------------------------------------------------------------------
# MPC (eqs. 4.18, 4.19)
# ---------------------------------------------------------------------------
_POTRF, _POTRS = scipy.linalg.get_lapack_funcs(("potrf", "potrs"),
                                               (np.empty(1),))


@dataclass(frozen=True)
class _MpcConstants:
    """The pieces of :func:`dcm_mpc` that depend on N, dt and f only."""
    dt2_j: np.ndarray        # dt^2 j (N,)
    dt2_jl_sum: np.ndarray   # dt^2 (j + l) (N, N)
    ptp_const: np.ndarray    # dt^4 j l (N - max(j, l)), lower triangle
    final: np.ndarray        # f (p p^T + v v^T) (N, N)
    p_row: np.ndarray        # final-position row of Phi_u^xi (N,)
    v_row: np.ndarray        # final-velocity row of Phi_u^xi (N,)
    i_dt: np.ndarray         # i dt, i = 1..N (N,)


@functools.lru_cache(maxsize=8)
def _mpc_constants(N: int, dt: float, f: float) -> _MpcConstants:
    dt2 = dt * dt
    j = np.arange(N, dtype=float)
    s0 = N - j
    p_row = 0.5 * dt2 + (N - 1 - j) * dt2
    v_row = np.full(N, dt)
    out = _MpcConstants(
        dt2_j=dt2 * j,
        dt2_jl_sum=dt2 * (j[:, None] + j[None, :]),
        ptp_const=dt2 * dt2 * (j[:, None] * j[None, :]) * s0[:, None],
        final=f * (p_row[:, None] * p_row[None, :]
                   + v_row[:, None] * v_row[None, :]),
        p_row=p_row, v_row=v_row, i_dt=dt * np.arange(1, N + 1))
    for a in dataclasses.astuple(out):
        a.setflags(write=False)
    return out


def dcm_mpc(xi0, xi_dot0, omega, omega_dot, vrp_ref, xi_ref, xi_dot_ref,
            dt: float, *, q: float = 1.0, r: float = 1e-4, f: float = 1e6,
            lam=None):
    """Linear MPC of the DCM over N = len(omega) - 1 steps, per axis.

    State [xi; xi_dot], input u = DCM acceleration, output y = VRP
    (eq. 4.18): A = [[1, dt], [0, 1]], B = [dt^2/2; dt],
    C_k = [1, -omega_k / (omega_k^2 - omega_dot_k)].  Cost (eq. 4.19)
    1/2 |v_y - v_ys|_Q^2 + 1/2 |v_u|_R^2 + 1/2 |v_xi - v_xis|_F^2 with
    Q = q I, R = r I, F = f S_N.  The normal equations A_u v_u = b_u are
    solved by one Cholesky factorisation for all three axes.

    Args:
        xi0, xi_dot0: initial DCM position and velocity (3,).
        omega, omega_dot: (N + 1,) on the window (index 0 = now).
        vrp_ref, xi_ref, xi_dot_ref: reverse-time plan (N + 1, 3).
        lam: omega^2 - omega_dot on the window if the caller has it
            (computed here otherwise).

    Returns:
        (xi, xi_dot, vrp), each (N + 1, 3), index 0 = the initial state.
    """
    N = len(omega) - 1
    if lam is None:
        lam = omega * omega - omega_dot
    c = omega / lam                                        # -C_k[1]
    dt2 = dt * dt
    k = _mpc_constants(N, float(dt), float(f))
    xi0 = np.asarray(xi0, float)
    xi_dot0 = np.asarray(xi_dot0, float)
    # Phi_u^y[i, j] = C_i A^(i-1-j) B = g_i - dt^2 j for j < i (i = 1..N),
    # g_i = dt^2/2 - c_i dt + dt^2 (i - 1).  Phi_u^yT Phi_u^y and
    # Phi_u^yT v follow from suffix sums over i, with no BLAS call (BLAS
    # threads cost more than the arithmetic at this size):
    # (Phi^T Phi)[j, l] = s2_m - dt^2 (j + l) s1_m + dt^4 j l s0_m, m =
    # max(j, l), s_p the suffix sums of g^p over i > m.  Only the lower
    # triangle (l <= j, m = j) is built: it is the upper triangle of the
    # Fortran-ordered transpose that LAPACK's Cholesky reads.
    g = 0.5 * dt2 - c[1:] * dt + k.dt2_j
    s1 = np.add.accumulate(g[::-1])[::-1]
    s2 = np.add.accumulate((g * g)[::-1])[::-1]
    lower = s2[:, None] - k.dt2_jl_sum * s1[:, None] + k.ptp_const
    if q != 1.0:                                           # x * 1 is x
        lower *= q
    lower += k.final
    lower.reshape(-1)[::N + 1] += r
    # Phi_0^y xi_0 - v_ys: C_i A^i xi_0 = xi_0 + (i dt - c_i) xi_dot_0.  The
    # per-axis arrays are (3, N), steps along the last axis.
    x0c, v0c = xi0[:, None], xi_dot0[:, None]
    y_free = x0c + (k.i_dt - c[1:]) * v0c - vrp_ref[1:].T
    t0 = np.add.accumulate(y_free[:, ::-1], axis=-1)[:, ::-1]
    t1 = np.add.accumulate((g * y_free)[:, ::-1], axis=-1)[:, ::-1]
    Pty = t1 - k.dt2_j * t0
    # Final state rows of Phi_u^xi and the free final-state error.
    e_pos = xi0 + N * dt * xi_dot0 - xi_ref[N]
    e_vel = xi_dot0 - xi_dot_ref[N]
    b_u = -q * Pty - f * (k.p_row * e_pos[:, None]
                          + k.v_row * e_vel[:, None])
    chol, info = _POTRF(lower.T, lower=False, overwrite_a=True, clean=False)
    if info != 0:
        raise np.linalg.LinAlgError(
            f"MPC normal equations not positive definite (potrf {info})")
    u = _POTRS(chol, b_u.T, lower=False, overwrite_b=True)[0].T
    xi_dot = np.empty((3, N + 1))
    xi_dot[:, 0] = xi_dot0
    np.add.accumulate(dt * u, axis=-1, out=xi_dot[:, 1:])
    xi_dot[:, 1:] += v0c
    xi = np.empty((3, N + 1))
    xi[:, 0] = xi0
    np.add.accumulate(dt * xi_dot[:, :-1] + 0.5 * dt2 * u, axis=-1,
                      out=xi[:, 1:])
    xi[:, 1:] += x0c
    vrp = xi - c * xi_dot                                  # (eq. 4.18)
    return xi.T, xi_dot.T, vrp.T


# ---------------------------------------------------------------------------
# Consistency figures
# ---------------------------------------------------------------------------
def consistency(traj: DcmTrajectory) -> dict:
    """Self-consistency figures of a plan (for the CLI JSON and tests).

    - ``dcm_residual_max``: max over steps (the MPC/plan junction step
      excluded) of |(xi_{k+1} - xi_k)/dt - (xi_dot_k + xi_dot_{k+1})/2|,
      with xi_dot from eq. 4.10 (m/s); O(dt^2) for the RK2 plan, 0 in the
      MPC window.
    - ``junction_gap_m``: |MPC xi_N - reverse-time xi_N| (m).
    - ``omega_residual_max``: the same one-step residual for omega with
      omega_dot from eq. 4.15 (rad/s^2).
    - ``com_height_error_max_m``: max |z_com - z_nominal| of the forward
      CoM (m) (time-varying omega only).
    - ``mpc_initial_error_m``: |xi_0 - given initial DCM| is 0 by
      construction, so this reports |xi_0 - reverse-time xi_0| (m), the
      inconsistency the MPC removes.
    """
    h = traj.dt
    N = traj.mpc_steps
    xi, xid = traj.dcm, traj.dcm_dot
    res = np.linalg.norm((xi[1:] - xi[:-1]) / h - 0.5 * (xid[1:] + xid[:-1]),
                         axis=1)
    if N > 0 and N < len(res):
        res[N] = 0.0
    w, wd = traj.omega, traj.omega_dot
    wres = np.abs((w[1:] - w[:-1]) / h - 0.5 * (wd[1:] + wd[:-1]))
    out = {
        "dcm_residual_max": float(res.max()),
        "junction_gap_m": float(np.linalg.norm(
            traj.dcm[N] - traj.dcm_reverse[N])) if N > 0 else 0.0,
        "omega_residual_max": float(wres.max()),
        "mpc_initial_error_m": float(np.linalg.norm(
            traj.dcm[0] - traj.dcm_reverse[0])),
    }
    if not traj.constant_omega:
        out["com_height_error_max_m"] = float(np.max(np.abs(
            traj.com[:, 2] - traj.com_height_nominal[:, 0])))
    return out


# ---------------------------------------------------------------------------
# Tracking (eqs. 3.19, 3.20)
# ---------------------------------------------------------------------------
@dataclass
class DcmTrackerConfig:
    """Gains of the DCM tracking law (eq. 3.19) and momentum objective
    (eq. 3.20).  Defaults are the hardware values of Sec. 3.7; use
    :meth:`simulation_ch4` for the Ch. 4 simulation set (Sec. 4.6).

    Args:
        k_xi: proportional gains [x, y, z] (1/s); Sec. 3.7: 2.5 horizontal,
            7.5 vertical ("a higher stiffness in the vertical axis was
            necessary ... due to the larger reaction forces").
        k_Xi: integral gains [x, y, z] (1/s^2); Sec. 3.7: 0.75.
        b_k: angular momentum damping (1/s), k_dot_d = -b_k k (eq. 3.20);
            Table 3.1 lists 0 for the angular momentum task.
        mass_kg: total mass (kg), Sec. 1.1: 60 kg.
        period_s: update period (s); the whole-body controller runs at
            150 Hz (Sec. 3.6).
    """
    k_xi: tuple = (2.5, 2.5, 7.5)
    k_Xi: tuple = (0.75, 0.75, 0.75)
    b_k: float = 0.0
    mass_kg: float = THOR_MASS_KG
    period_s: float = 1.0 / 150.0

    @classmethod
    def simulation_ch4(cls, **kwargs) -> "DcmTrackerConfig":
        """Sec. 4.6 gains: k_xi = 2.0, k_Xi = 0.3 on every axis."""
        return cls(k_xi=(2.0, 2.0, 2.0), k_Xi=(0.3, 0.3, 0.3), **kwargs)

    def __post_init__(self):
        for name in ("k_xi", "k_Xi"):
            v = np.broadcast_to(np.asarray(getattr(self, name), float), (3,))
            if not (np.all(np.isfinite(v)) and np.all(v >= 0)):
                raise ThorInputError(f"{name} must be 3 finite gains >= 0")
            setattr(self, name, tuple(float(x) for x in v))
        if not (self.b_k >= 0 and self.mass_kg > 0 and self.period_s > 0):
            raise ThorInputError("need b_k >= 0, mass_kg > 0, period_s > 0")


def dcm_from_com(com, com_dot, omega: float) -> np.ndarray:
    """The time-varying DCM xi = x + x_dot / omega (eq. 4.6)."""
    return np.asarray(com, float) + np.asarray(com_dot, float) / omega


def vrp_command(dcm, dcm_ref, dcm_dot_ref, dcm_error_integral, omega: float,
                omega_dot: float, k_xi, k_Xi) -> np.ndarray:
    """Commanded VRP of the DCM tracking law (eq. 3.19):

    r_vrp = xi - (xi_dot_r + k_xi (xi_r - xi) + k_Xi int(xi_r - xi) dt)
                 / (omega - omega_dot / omega).

    Raises:
        ValueError: omega - omega_dot / omega <= 0 (uncontrollable).
    """
    a = omega - omega_dot / omega                          # (eq. 4.10)
    if not a > 0:
        raise ValueError(
            f"omega - omega_dot/omega = {a:g} must be > 0 (eq. 3.19)")
    xi = np.asarray(dcm, float)
    e = np.asarray(dcm_ref, float) - xi
    v = (np.asarray(dcm_dot_ref, float) + np.asarray(k_xi) * e
         + np.asarray(k_Xi) * np.asarray(dcm_error_integral, float))
    return xi - v / a                                      # (eq. 3.19)


def momentum_rate_desired(com, vrp, omega: float, omega_dot: float,
                          mass_kg: float, angular_momentum=None,
                          b_k: float = 0.0) -> np.ndarray:
    """Desired centroidal momentum rate (eq. 3.20), Drake order
    [k_dot; l_dot] (6,):  l_dot = m (omega^2 - omega_dot)(x - r_vrp) (total
    linear momentum rate, gravity included: sum f_c - m g), k_dot = -b_k k
    (zero if ``angular_momentum`` is None)."""
    lam = omega * omega - omega_dot
    l_dot = mass_kg * lam * (np.asarray(com, float)
                             - np.asarray(vrp, float))     # (eq. 3.20)
    k_dot = (np.zeros(3) if angular_momentum is None
             else -b_k * np.asarray(angular_momentum, float))
    return np.concatenate([k_dot, l_dot])


def with_config(config: DcmPlannerConfig, **changes) -> DcmPlannerConfig:
    """A copy of ``config`` with ``changes`` applied."""
    return dataclasses.replace(config, **changes)
