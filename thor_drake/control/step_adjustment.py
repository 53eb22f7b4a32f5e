"""Step adjustment: where, and how soon, to put the swing foot down when
the DCM has been pushed out of what the stance foot's CoP can absorb.

Pure numpy and quadprog; no Drake import.

The method is the DCM-offset step-timing QP of Khadiv, Herzog, Moosavian
and Righetti ("Step timing adjustment: a step toward generating robust
gaits", Humanoids 2016), in its linear form.  With the VRP held at
``u0`` (a point of the stance sole) for the rest of the swing, the DCM
(eq. 4.6 with constant omega) evolves as

    xi(t) = u0 + (xi_now - u0) exp(omega (t - t_now)),

so at the touchdown, ``T`` from now, it is ``u0 + (xi_now - u0) tau`` with
``tau = exp(omega T)``.  The plan's touchdown has the DCM at the offset
``b_nom = xi_plan(t_td) - u_nom`` from the planned foothold ``u_nom``.  The
QP chooses the foothold ``u``, ``tau`` and the offset ``b`` that satisfy

    u + b = u0 + (xi_now - u0) tau                       (2 equalities)

and stay closest to the plan:

    min  w_u |u - u_nom|^2 + w_tau (tau / tau_nom - 1)^2 + w_b |b - b_nom|^2

subject to the foothold's kinematic box in the stance sole's frame (step
length, step width with no leg crossing) and within ``max_m`` of the
planned foothold, and ``tau`` between ``exp(omega T_min)`` and
``tau_nom`` (the swing can end sooner than planned, not later).  A large
``w_b`` keeps the touchdown's DCM offset, and so the steps after it,
near the plan's; the foothold and the timing take the error.

After the QP, :func:`stance_vrp_shift` moves the held VRP inside the
stance sole so that the touchdown DCM lands on the line from the stance
to the new foothold (the QP's offset ``b`` keeps the plan's, which beside
a step cut short by the length limit leaves the DCM outside the double
support's polygon); the QP's foothold and timing stay as solved.

What it assumes: omega constant over the rest of the swing (the hardware
gait keeps the CoM height constant; the plan's omega varies by well under
1 % there), the VRP at ``u0`` (the tracking law keeps the CoP near its
reference, here ``u0``), the ground around each planned foothold level
at the foothold's height within ``max_m`` (the controller knows no
terrain), and a swing foot that can reach the new foothold in the time
left (``min_swing_s``, the shortest remaining swing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from thor_drake.control.swing import late_limit_time


@dataclass(frozen=True)
class StepLimits:
    """The foothold's kinematic box in the stance sole's frame (x forward,
    y to the left) and its largest distance from the planned one [m].

    Attributes:
        max_forward_m, max_backward_m: step length range of the swing
            sole's origin ahead of (behind) the stance sole's.
        min_width_m, max_width_m: the swing sole's distance to the side of
            its own leg: the left foot at y >= min_width_m, the right at
            y <= -min_width_m; min_width_m > the sole width keeps the legs
            from crossing.
        max_m: largest move of the foothold from the planned one, per
            axis.
    """
    max_forward_m: float = 0.45
    max_backward_m: float = 0.30
    min_width_m: float = 0.16
    max_width_m: float = 0.45
    max_m: float = 0.30


@dataclass(frozen=True)
class Adjustment:
    """A solved adjustment: the foothold ``u`` (x, y) [m], the remaining
    swing time ``T`` [s] and the touchdown DCM offset ``b`` [m]."""
    u: np.ndarray
    T: float
    b: np.ndarray
    tau: float


def predicted_touchdown_dcm(xi, u0, omega, T):
    """The DCM (x, y) at ``T`` from now with the VRP held at ``u0``."""
    xi, u0 = np.asarray(xi, float)[0:2], np.asarray(u0, float)[0:2]
    return u0 + (xi - u0) * math.exp(omega * T)


def solve_adjustment(*, xi, u0, u_nom, b_nom, omega, T_nom, T_min,
                     stance_xy, stance_yaw, swing_left: bool,
                     limits: StepLimits = StepLimits(),
                     w_u: float = 1.0, w_tau: float = 1.0,
                     w_b: float = 1000.0) -> Adjustment:
    """The QP of the module docstring.

    Args:
        xi: the DCM now (x, y[, z]) [m].
        u0: the stance VRP held for the rest of the swing (x, y) [m].
        u_nom: the planned foothold (x, y) [m].
        b_nom: the plan's DCM offset from u_nom at the touchdown [m].
        omega: sqrt(g / Delta z) [1/s].
        T_nom: the planned remaining swing time [s] (> 0).
        T_min: the shortest remaining swing allowed [s] (clipped to T_nom).
        stance_xy, stance_yaw: the stance sole's position and yaw.
        swing_left: the swing foot is the left one.
        limits: the kinematic box.

    Returns:
        The Adjustment.  If the kinematic box and the ``max_m`` box about
        the planned foothold do not meet (a planned foothold far outside
        the kinematic box, after earlier adjustments), the kinematic box
        alone; ValueError if that fails too.
    """
    import quadprog

    xi = np.asarray(xi, float)[0:2]
    u0 = np.asarray(u0, float)[0:2]
    u_nom = np.asarray(u_nom, float)[0:2]
    b_nom = np.asarray(b_nom, float)[0:2]
    T_nom = float(T_nom)
    if not T_nom > 0:
        raise ValueError(f"T_nom must be > 0, got {T_nom}")
    T_lo = min(float(T_min), T_nom)
    tau_nom = math.exp(omega * T_nom)
    tau_lo = math.exp(omega * T_lo)
    # Variables z = [u (2), s (1), b (2)], s = tau / tau_nom (scaled).
    G = np.diag([w_u, w_u, w_tau, w_b, w_b]).astype(float)
    a = np.concatenate([w_u * u_nom, [w_tau], w_b * b_nom])
    d = xi - u0
    # Equalities: u + b - d tau_nom s = u0.
    Aeq = np.zeros((2, 5))
    Aeq[0, 0] = Aeq[1, 1] = 1.0
    Aeq[0, 3] = Aeq[1, 4] = 1.0
    Aeq[:, 2] = -d * tau_nom
    beq = u0.copy()
    # Inequalities C^T z >= c.
    rows, rhs = [], []
    c, s = math.cos(stance_yaw), math.sin(stance_yaw)
    ex, ey = np.array([c, s]), np.array([-s, c])
    p = np.asarray(stance_xy, float)[0:2]
    side = 1.0 if swing_left else -1.0
    for n, lo, hi in ((ex, -limits.max_backward_m, limits.max_forward_m),
                      (side * ey, limits.min_width_m, limits.max_width_m)):
        rows.append(np.concatenate([n, [0, 0, 0]]))
        rhs.append(lo + n @ p)
        rows.append(np.concatenate([-n, [0, 0, 0]]))
        rhs.append(-(hi + n @ p))
    e = np.zeros(5)
    e[2] = 1.0
    rows.append(e)
    rhs.append(tau_lo / tau_nom)
    rows.append(-e)
    rhs.append(-1.0)
    near, near_rhs = [], []
    for k in range(2):
        e = np.zeros(5)
        e[k] = 1.0
        near.append(e)
        near_rhs.append(u_nom[k] - limits.max_m)
        near.append(-e)
        near_rhs.append(-(u_nom[k] + limits.max_m))
    z = None
    for extra, extra_rhs in ((near, near_rhs), ([], [])):
        C = np.vstack([Aeq] + [np.asarray(rows + extra)]).T
        b = np.concatenate([beq, rhs, extra_rhs])
        try:
            z = quadprog.solve_qp(G, a, C, b, meq=2)[0]
            break
        except ValueError as err:
            last = err
    if z is None:
        raise ValueError(f"no foothold within the step limits: {last}")
    tau = float(z[2] * tau_nom)
    T = math.log(max(tau, 1.0)) / omega
    return Adjustment(u=z[0:2].copy(), T=T, b=z[3:5].copy(), tau=tau)


def stance_vrp_shift(*, xi, u0, u, omega, T, sole, inset_m: float = 0.02
                     ) -> np.ndarray:
    """The stance VRP for the rest of an adjusted swing that puts the
    touchdown DCM on the segment from ``u0`` (the stance's VRP) to the new
    foothold ``u``, or as far towards it as the stance sole allows.

    The foothold QP holds the VRP at ``u0``.  Where it cannot put the
    foothold far enough (a push beyond the step-length limit), the
    touchdown DCM lands beside the line from the stance to the new foot:
    outside the double support's polygon, which no CoP can then correct
    (measured: a 25 N s forward push left the DCM 16 cm to the right of
    the new left foot, and the double support rolled THOR over its right
    foot).  With the VRP at ``v`` the touchdown DCM is
    ``tau xi - (tau - 1) v`` (``tau = exp(omega T)``), so a target ``g``
    needs ``v = (tau xi - g) / (tau - 1)``; ``v`` moves from ``u0``
    towards that along a line, up to the stance sole shrunk by
    ``inset_m`` (``sole``: its 4 corners, N x 2).

    Returns the VRP (x, y)."""
    xi = np.asarray(xi, float)[0:2]
    u0 = np.asarray(u0, float)[0:2]
    u = np.asarray(u, float)[0:2]
    tau = math.exp(omega * T)
    if not tau > 1.0 + 1e-9:
        return u0.copy()
    pred = tau * xi - (tau - 1.0) * u0
    d = u - u0
    s = float(np.clip((pred - u0) @ d / max(d @ d, 1e-18), 0.0, 1.0))
    goal = u0 + s * d
    v_full = (tau * xi - goal) / (tau - 1.0)
    # Largest beta in [0, 1] with u0 + beta (v_full - u0) inside the
    # shrunk sole (convex: one bound per edge).
    from scipy.spatial import ConvexHull

    eq = ConvexHull(np.asarray(sole, float)).equations
    n, c = eq[:, :2], eq[:, 2] + inset_m
    step = v_full - u0
    beta = 1.0
    for ni, ci in zip(n, c):
        a0 = ni @ u0 + ci           # <= 0 inside
        a1 = ni @ step
        if a0 > 0.0:
            return u0.copy()        # u0 already outside the shrunk sole
        if a1 > 1e-12:
            beta = min(beta, -a0 / a1)
    return u0 + max(beta, 0.0) * step


def support_margin(p, corners) -> float:
    """How far (m) the point ``p`` (x, y) is inside the convex hull of
    ``corners`` (N x 2): positive inside (the distance to the nearest
    edge), negative outside (the largest violation of an edge's line, at
    most the distance to the polygon)."""
    from scipy.spatial import ConvexHull

    hull = ConvexHull(np.asarray(corners, float))
    d = hull.equations[:, :2] @ np.asarray(p, float)[0:2] \
        + hull.equations[:, 2]
    return float(-np.max(d))


def nearest_in_hull(p, corners) -> np.ndarray:
    """The point of the convex hull of ``corners`` (N x 2) nearest to
    ``p`` (x, y): ``p`` itself if it is inside."""
    from scipy.spatial import ConvexHull

    pts = np.asarray(corners, float)
    hull = ConvexHull(pts)
    p = np.asarray(p, float)[0:2]
    if np.all(hull.equations[:, :2] @ p + hull.equations[:, 2] <= 0.0):
        return p.copy()
    v = pts[hull.vertices]
    best, best_d = None, math.inf
    for a, b in zip(v, np.roll(v, -1, axis=0)):
        ab = b - a
        s = float(np.clip((p - a) @ ab / max(ab @ ab, 1e-18), 0.0, 1.0))
        q = a + s * ab
        d = float(np.linalg.norm(p - q))
        if d < best_d:
            best, best_d = q, d
    return best


def sole_corners(feet, heel_x, toe_x, half_width):
    """The 4 corners (x, y) of each sole of ``feet`` (rows x, y, z, yaw)."""
    out = []
    for f in np.atleast_2d(np.asarray(feet, float)):
        c, s = math.cos(f[3]), math.sin(f[3])
        for x in (heel_x, toe_x):
            for y in (-half_width, half_width):
                out.append([f[0] + c * x - s * y, f[1] + s * x + c * y])
    return np.asarray(out)


def _quintic_full(t, t0, t1, x0, v0, a0, x1, v1, a1):
    """Quintic on [t0, t1] with the given end positions, velocities and
    accelerations (arrays broadcast); (x, v, a) at t, clamped."""
    T = t1 - t0
    x0, v0, a0, x1, v1, a1 = (np.asarray(q, float)
                              for q in (x0, v0, a0, x1, v1, a1))
    if T <= 0:
        return x1.copy(), np.zeros_like(x1) + v1, np.zeros_like(x1) + a1
    tau = min(max(t - t0, 0.0), T)
    c0, c1, c2 = x0, v0, 0.5 * a0
    # Solve for c3, c4, c5 from the end conditions.
    h = x1 - (c0 + c1 * T + c2 * T * T)
    hv = v1 - (c1 + 2 * c2 * T)
    ha = a1 - 2 * c2
    T2, T3 = T * T, T ** 3
    c3 = (10 * h - 4 * hv * T + 0.5 * ha * T2) / T3
    c4 = (-15 * h + 7 * hv * T - ha * T2) / (T3 * T)
    c5 = (6 * h - 3 * hv * T + 0.5 * ha * T2) / (T3 * T2)
    s = tau
    x = c0 + c1 * s + c2 * s ** 2 + c3 * s ** 3 + c4 * s ** 4 + c5 * s ** 5
    v = c1 + 2 * c2 * s + 3 * c3 * s ** 2 + 4 * c4 * s ** 3 + 5 * c5 * s ** 4
    a = 2 * c2 + 6 * c3 * s + 12 * c4 * s ** 2 + 20 * c5 * s ** 3
    if t > t1:
        return x1.copy(), np.zeros_like(x1) + v1, np.zeros_like(x1) + a1
    return x, v, a


@dataclass(frozen=True)
class RetargetedSwing:
    """A swing reference sent, from its state at ``t_a``, to a new
    foothold ``p1`` at a new touchdown time ``t1`` (the same interface as
    :class:`~thor_drake.control.swing.SwingTrajectory`).

    x, y and yaw: quintics from the reference's position, velocity and
    acceleration at ``t_a`` to the foothold at rest by ``t_xy`` (the same
    fraction of what is left of the swing as the original's
    ``xy_fraction``).  z: up to the original apex height by the middle of
    what is left if the foot is below it and at least ``min_rise_s``
    remain, then down to ``depth_m`` below the foothold at the touchdown
    speed at ``t1`` (each a quintic with continuous velocity and
    acceleration at ``t_a``); after ``t1`` the late descent of the
    original.  So the reference is continuous in position, velocity and
    acceleration at ``t_a``.

    Attributes:
        t0: the original lift-off (for the swing fraction) [s].
        t_a: when the swing was retargeted [s].
        t1: the new planned touchdown [s].
        p0: the original lift-off position (for logs) [m].
        p1: the new foothold [m].
        yaw1: the foothold yaw [rad].
        state_a: (p, v, a, yaw, yaw_rate, yaw_acc) of the reference at t_a.
        apex_z, touchdown_speed, late_limit_m, depth_m, xy_fraction: as
            the original's.
    """
    t0: float
    t_a: float
    t1: float
    p0: np.ndarray
    p1: np.ndarray
    yaw0: float
    yaw1: float
    state_a: tuple
    apex_z: float
    touchdown_speed: float
    late_limit_m: float
    depth_m: float
    xy_fraction: float
    min_rise_s: float = 0.3

    @property
    def t_limit(self) -> float:
        return late_limit_time(self.t1, self.touchdown_speed,
                               self.late_limit_m, self.depth_m)

    def __call__(self, t: float):
        p_a, v_a, a_a, y_a, yd_a, ydd_a = self.state_a
        t_xy = self.t_a + self.xy_fraction * (self.t1 - self.t_a)
        p, v, a = _quintic_full(t, self.t_a, t_xy, p_a[0:2], v_a[0:2],
                                a_a[0:2], self.p1[0:2], np.zeros(2),
                                np.zeros(2))
        dyaw = (self.yaw1 - y_a + math.pi) % (2 * math.pi) - math.pi
        y, yd, ydd = _quintic_full(t, self.t_a, t_xy, y_a, yd_a, ydd_a,
                                   y_a + dyaw, 0.0, 0.0)
        vd = self.touchdown_speed
        z_end = self.p1[2] - self.depth_m
        rise = (p_a[2] < self.apex_z - 1e-3
                and self.t1 - self.t_a >= 2 * self.min_rise_s)
        t_m = 0.5 * (self.t_a + self.t1)
        if t > self.t1:
            drop = min(self.depth_m + vd * (t - self.t1), self.late_limit_m)
            z = self.p1[2] - drop
            zd = -vd if drop < self.late_limit_m else 0.0
            zdd = 0.0
        elif rise and t <= t_m:
            z, zd, zdd = _quintic_full(t, self.t_a, t_m, p_a[2], v_a[2],
                                       a_a[2], self.apex_z, 0.0, 0.0)
        elif rise:
            z, zd, zdd = _quintic_full(t, t_m, self.t1, self.apex_z, 0.0,
                                       0.0, z_end, -vd, 0.0)
        else:
            z, zd, zdd = _quintic_full(t, self.t_a, self.t1, p_a[2],
                                       v_a[2], a_a[2], z_end, -vd, 0.0)
        pos = np.array([p[0], p[1], float(z)])
        vel = np.array([v[0], v[1], float(zd)])
        acc = np.array([a[0], a[1], float(zdd)])
        return pos, vel, acc, float(y), float(yd), float(ydd)


def retarget(swing, t: float, p1, yaw1: float, t1: float,
             min_rise_s: float = 0.3) -> RetargetedSwing:
    """``swing`` (a SwingTrajectory or RetargetedSwing) from its reference
    at ``t`` to the foothold ``p1`` (x, y, z) with ``yaw1`` at ``t1``."""
    return RetargetedSwing(
        t0=swing.t0, t_a=float(t), t1=float(t1),
        p0=np.asarray(swing.p0, float).copy(),
        p1=np.asarray(p1, float).copy(), yaw0=float(swing.yaw0),
        yaw1=float(yaw1), state_a=tuple(swing(t)), apex_z=swing.apex_z,
        touchdown_speed=swing.touchdown_speed,
        late_limit_m=swing.late_limit_m, depth_m=swing.depth_m,
        xy_fraction=swing.xy_fraction, min_rise_s=min_rise_s)
