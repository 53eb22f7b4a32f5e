"""State estimator of the locomotion framework (Sec. 3.6.2).

Reads only what THOR sends over the bus -- joint encoders (quantized
positions and their filtered derivative), the pelvis AHRS (orientation and
body-frame angular velocity) -- plus the controller's own support state and
the previous tick's optimized accelerations.  Never the true state.

Positions (not filtered, as on THOR):
    joints: the absolute encoders; pelvis orientation: the AHRS; pelvis
    position from leg kinematics averaged over the active contacts
    (eq. 3.27): p_P = 1/N sum_c (p_c^anchor - R_WP p_c^P(q)), where
    p_c^P(q) is the contact corner in the pelvis frame (forward
    kinematics) and p_c^anchor its world position, latched when the
    contact becomes active (heel-strike) and constant during the support
    phase.  At start-up every anchor is placed with both soles level on the
    ground (``ground_height``) and the pelvis above ``xy`` -- the robot's
    map origin.

Velocities: a SISO kinematic Kalman filter per coordinate (eqs. 3.28-3.29)
    v_k^- = v_{k-1}^+ + dT u_k,   v_k^+ = v_k^- + K (y_k - (v_k^- + dT/2 u_k))
with u_k the previous controller tick's QP acceleration (read from the
controller's discrete-state output: no algebraic loop) and the steady-state
gain K = P / (P + R), P = (Q + sqrt(Q^2 + 4 Q R)) / 2 the steady-state a
priori covariance of the scalar random walk with process variance
Q = (sigma_a dT)^2 and measurement variance R = sigma_y^2.
Measurements y: joint velocities from the encoder derivative; pelvis
angular velocity from the AHRS gyro (rotated to world); pelvis linear
velocity from leg kinematics with the active contacts at rest,
v_P = mean_c (-w x (p_c - p_P) - J_c,joints qdot).

Sensor noise in simulation (the station's SensorConfig): 15-bit encoder
quantization (2 pi / 2^15 = 1.9e-4 rad), AHRS attitude 0.0087 rad and gyro
0.01 rad/s RMS per axis, foot F/T 1 N / 0.1 N m RMS -- all seeded.

Fault injection: ``inject_nan_at_s`` >= 0 makes the output NaN from that
time on for ``inject_nan_duration_s`` rounded up to whole estimator ticks
(to exercise the controller's fallback in system tests).  The estimator
runs at 500 Hz and the whole-body controller at 150 Hz: a NaN lasting one
2 ms tick is only seen when a controller tick falls inside it, so the
default lasts one controller period (1/150 s -> 4 ticks, 8 ms).  Readers
updating at the same instant as an estimator tick see the previous tick's
output, so the NaN is visible in (t0, t0 + n dT]: a window of at least one
controller period always holds a controller tick.
"""

import dataclasses as dc
import math

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.systems.framework import LeafSystem

from thor_drake import conventions as cv


@dc.dataclass
class KalmanEstimator:
    """Settings of the Sec. 3.6.2 estimator.

    Attributes:
        rate_hz: update rate (Hz); 500 = the sensor bus rate (Sec. 2.3.2).
        joint_accel_std: process std of the joint accelerations (rad/s^2)
            -- how far the true accelerations stray from the QP's.
        joint_velocity_std: measurement std of the encoder velocity
            (rad/s): 15-bit quantization over 2 ms (0.1 rad/s per sample)
            after the station's 50 Hz filter.
        base_accel_std: process std of the pelvis accelerations (m/s^2 and
            rad/s^2).
        base_velocity_std: measurement std of the kinematic pelvis velocity
            and the gyro (m/s, rad/s).
        attitude_filter_hz: corner of the complementary filter that blends
            the integrated gyro with the AHRS attitude (Hz).  The station
            models the AHRS attitude error as white noise per 2 ms sample
            (0.5 deg RMS), whereas a real AHRS fuses its gyro internally and
            its attitude error is slow: unfiltered, 0.5 deg of jitter moves
            the kinematic pelvis (eq. 3.27) by ~7 mm per sample.  0.5 Hz
            leaves ~0.03 deg.  0 uses the raw AHRS attitude (eq. 3.27 as
            written).
        inject_nan_at_s: fault injection time (s); negative disables it.
        inject_nan_duration_s: how long the injected NaN lasts (s), rounded
            up to whole estimator ticks.  Default one period of THOR's
            150 Hz whole-body controller (Sec. 3.6), so that the
            controller sees the fault whatever the phase of its ticks; set
            it to the controller period when that runs slower.
        contact_force_on_n: a foot the behaviour counts as in contact
            enters the kinematic pelvis estimate (eq. 3.27) once its F/T
            normal force exceeds this (N), and its contact points are
            latched then (heel-strike).  The behaviour's touchdown fires
            on the first few newtons (8 N, for latency); through the SEAs
            a landing sole can still rebound off the ground for a quarter
            second and come down a few millimetres away, and one latched
            on first touch carries that offset into every later step.
            50 N is 8% of THOR's weight and 50x the sensor noise.
            0 disables the force gate (the behaviour's contact state
            alone, eq. 3.27 as written).
        contact_force_off_n: a foot in the estimate leaves it when its
            normal force falls below this (N) -- a rebound, or the end of
            the unloading before lift-off -- and is latched anew when it
            next exceeds ``contact_force_on_n`` (hysteresis).  When no
            foot the behaviour counts as in contact passes the gate, the
            behaviour's contact state is used alone.
        level_latch_max_m: at a latch, when the heights of the sole's
            contact points spread by less than this (m), give all four the
            height of the lowest one.  A sole is latched while it lands on
            its heel or toe edge, the other edge still a few millimetres
            up; it then comes down flat, and a height latched on the
            raised edge lifts the pelvis estimate by half the gap for good
            (2.5 mm per such landing through the SEAs).  A sole latched
            more tilted than this is latched as it is: levelled, it would
            pull the estimate down by a quarter of the spread until it
            lands flat (a 5 cm spread: 24 mm, enough to trip the walk),
            and such a landing rebounds and is latched anew anyway.  The
            whole-body controller treats every contact as a flat sole, so
            levelling assumes what it assumes; 0 (the default) latches
            each point where it is (eq. 3.27 as written): with
            ``rest_rate_rad_s`` the sole is latched once it has come to
            rest, so there is nothing to level.
        rest_rate_rad_s: a loaded sole enters the estimate only once it
            has stopped rotating: once its orientation (leg kinematics and
            the filtered attitude) moves slower than this (rad/s), judged
            as its distance from a low-passed copy of itself (time
            constant ``rest_filter_s``) against ``rest_rate_rad_s *
            rest_filter_s``.  Eq. 3.27 takes the contact points to be at
            rest; a sole that lands on its toe carries 50 N while its
            heel is still 1-2 cm up, and latched then it lifts the
            estimate by 4-8 mm when the heel comes down.  A landing sole
            turns at 0.3-1 rad/s; a resting one reads about 0.01 rad/s
            (encoder quantization over the filter's 20 ms).  0 disables
            the rest check (the force gate alone).
        rest_filter_s: time constant of the rest check's low-pass (s).
        rest_timeout_s: a sole loaded above ``contact_force_on_n`` for
            this long without a break enters the estimate even if it has
            not come to rest (s): a sole that rocks on after landing must
            not leave the other one to carry the estimate alone into the
            next step.  0.2 s is twice the behaviour's load ramp.
    """
    rate_hz: float = 500.0
    joint_accel_std: float = 20.0
    joint_velocity_std: float = 0.03
    base_accel_std: float = 5.0
    base_velocity_std: float = 0.02
    attitude_filter_hz: float = 0.5
    inject_nan_at_s: float = -1.0
    inject_nan_duration_s: float = 1.0 / 150.0
    contact_force_on_n: float = 50.0
    contact_force_off_n: float = 20.0
    level_latch_max_m: float = 0.0
    rest_rate_rad_s: float = 0.1
    rest_filter_s: float = 0.02
    rest_timeout_s: float = 0.2


def validate_fault_injection(config: KalmanEstimator) -> None:
    """ThorInputError (naming the scenario key) on a bad fault setting."""
    from thor_drake.errors import ThorInputError

    key = "controller.estimator."
    at, dur = config.inject_nan_at_s, config.inject_nan_duration_s
    if not (isinstance(at, (int, float)) and math.isfinite(at)):
        raise ThorInputError(f"{key}inject_nan_at_s must be a finite "
                             f"number, got {at!r}")
    if not (isinstance(dur, (int, float)) and math.isfinite(dur)
            and dur > 0):
        raise ThorInputError(f"{key}inject_nan_duration_s must be > 0, "
                             f"got {dur!r}")
    on, off = config.contact_force_on_n, config.contact_force_off_n
    for name, val in (("contact_force_on_n", on),
                      ("contact_force_off_n", off),
                      ("level_latch_max_m", config.level_latch_max_m),
                      ("rest_rate_rad_s", config.rest_rate_rad_s)):
        if not (isinstance(val, (int, float)) and math.isfinite(val)
                and val >= 0):
            raise ThorInputError(f"{key}{name} must be a finite number "
                                 f">= 0, got {val!r}")
    if not (isinstance(config.rest_timeout_s, (int, float))
            and config.rest_timeout_s > 0):
        raise ThorInputError(f"{key}rest_timeout_s must be > 0, got "
                             f"{config.rest_timeout_s!r}")
    tau = config.rest_filter_s
    if not (isinstance(tau, (int, float)) and math.isfinite(tau)
            and tau > 0):
        raise ThorInputError(f"{key}rest_filter_s must be > 0, got {tau!r}")
    if on > 0 and off > on:
        raise ThorInputError(
            f"{key}contact_force_off_n ({off}) must not exceed "
            f"contact_force_on_n ({on})")


def nan_window(config: KalmanEstimator):
    """(t_start, t_end) of the estimator ticks whose output is made NaN
    (ticks t with t_start <= t < t_end), or None when fault injection is
    off.  The fault covers ceil(duration / dT) ticks (at least one) from
    the tick nearest ``inject_nan_at_s``."""
    if not config.inject_nan_at_s >= 0:
        return None
    dt = 1.0 / config.rate_hz
    ticks = max(1, math.ceil(config.inject_nan_duration_s / dt - 1e-9))
    t0 = config.inject_nan_at_s - 0.5 * dt
    return t0, t0 + ticks * dt


def steady_state_gain(process_var: float, measurement_var: float) -> float:
    """K = P / (P + R) (eq. 3.29) of the scalar filter (eq. 3.28), with P
    the steady-state a priori covariance: P^2 - Q P - Q R = 0."""
    Q, R = process_var, measurement_var
    if R <= 0:
        return 1.0
    P = 0.5 * (Q + math.sqrt(Q * Q + 4.0 * Q * R))
    return P / (P + R)


def pelvis_velocity_from_contacts(w_world, p_rel, R_WP, J_P, qdot):
    """Pelvis linear velocity with the given contact points at rest:
    v_P = mean_c (-w x r_c - R_WP J_c qdot), r_c = p_c - p_P (world axes),
    J_c the (3 per point) joint Jacobian of the points in the pelvis
    frame."""
    # R_WP applied per point: (J_P qdot) as (n, 3) rows times R_WP^T (the
    # block-diagonal kron(I_n, R_WP) without its zero blocks).
    vc = (J_P @ qdot).reshape(-1, 3) @ R_WP.T
    wx, wy, wz = w_world
    px, py, pz = p_rel[:, 0], p_rel[:, 1], p_rel[:, 2]
    n = len(p_rel)
    # mean_c (-w x r_c - vc_c), the cross product written out.
    return np.array([(wz * py - wy * pz - vc[:, 0]).sum(),
                     (wx * pz - wz * px - vc[:, 1]).sum(),
                     (wy * px - wx * py - vc[:, 2]).sum()]) / n


def latch_corners(pelvis, p_rel, level_max: float):
    """World positions of a sole's contact points at heel-strike: the
    pelvis estimate plus the points' kinematic offsets (world axes); when
    their heights spread by less than ``level_max`` (m), every point at
    the height of the lowest one (the sole comes to rest flat on what it
    touched first)."""
    a = np.asarray(pelvis, float) + np.asarray(p_rel, float)
    z = a[:, 2]
    if z.max() - z.min() < level_max:
        a[:, 2] = z.min()
    return a


def sole_normals(p_rel):
    """(6,) unit normals [left; right] of the two soles' contact-point
    planes, from their (8, 3) positions (world axes, any origin)."""
    c = np.asarray(p_rel, float).tolist()
    out = []
    # The two diagonals of each sole, (3 - 0) x (1 - 2), in plain floats
    # (numpy's per-call overhead dominates at this size).
    for k in (0, 4):
        ax, ay, az = (c[k + 3][i] - c[k][i] for i in range(3))
        bx, by, bz = (c[k + 1][i] - c[k + 2][i] for i in range(3))
        nx, ny, nz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        r = math.sqrt(nx * nx + ny * ny + nz * nz)
        out += [nx / r, ny / r, nz / r]
    return np.array(out)


def kalman_step(v_prev, u, y, dt, K):
    """One SISO step of eq. 3.28 (elementwise): A = 1, B = dT, C = 1,
    D = dT / 2."""
    v_minus = v_prev + dt * u
    return v_minus + K * (y - (v_minus + 0.5 * dt * u))


_I3 = np.eye(3)


def _exp_so3(w):
    wx, wy, wz = float(w[0]), float(w[1]), float(w[2])
    th = math.sqrt(wx * wx + wy * wy + wz * wz)
    K = np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]])
    if th < 1e-12:
        return _I3 + K
    return (_I3 + math.sin(th) / th * K
            + (1 - math.cos(th)) / th ** 2 * K @ K)


def attitude_filter_step(R_prev, w_world, R_meas, dt, alpha):
    """Complementary attitude filter: propagate with the gyro (world
    angular velocity), then move a fraction ``alpha`` of the way to the
    AHRS attitude along the geodesic."""
    from thor_drake.control.tasks import rotation_error

    R = _exp_so3(np.asarray(w_world) * dt) @ R_prev
    R = _exp_so3(alpha * rotation_error(R_meas, R)) @ R
    u, _, vt = np.linalg.svd(R)
    return u @ vt


def quat_to_rot(q):
    w, x, y, z = (float(c) for c in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


class StateEstimator(LeafSystem):
    """Pelvis pose from leg kinematics + AHRS (eq. 3.27) and a kinematic
    Kalman filter on the velocities (eqs. 3.28-3.29).

    .. pydrake_system::

        name: StateEstimator
        input_ports:
        - joint_position_measured   (30)
        - joint_velocity_estimated  (30)
        - imu_orientation           (4, wxyz)
        - imu_angular_velocity      (3, AHRS frame)
        - support_state             (2, contact weights [left, right])
        - qdd_optimized             (36, the previous controller tick)
        - foot_wrench_left          (6, [torque; force] at the F/T
                                     sensor; optional: unconnected, the
                                     force gate is off)
        - foot_wrench_right         (6)
        output_ports:
        - state_estimated  (73: the controller model's [q; v])
    """

    def __init__(self, *, config: KalmanEstimator, controller_model,
                 ground_height: float = 0.0, xy=(0.0, 0.0)):
        super().__init__()
        from thor_drake.model import SOLE_CORNERS

        self._cfg = config
        self._cm = controller_model
        cm = controller_model
        self._plant = cm.plant
        self._ctx = cm.new_context()   # per-call cache
        self._dt = 1.0 / config.rate_hz
        self._corners = SOLE_CORNERS
        self._Kj = steady_state_gain((config.joint_accel_std * self._dt) ** 2,
                                     config.joint_velocity_std ** 2)
        self._Kb = steady_state_gain((config.base_accel_std * self._dt) ** 2,
                                     config.base_velocity_std ** 2)
        self._ground = float(ground_height)
        validate_fault_injection(config)
        self._nan_window = nan_window(config)
        self._xy = np.asarray(xy, float)
        ahrs = cm.plant.GetFrameByName(cv.AHRS_FRAME)
        self._R_PA = ahrs.CalcPose(
            self._ctx, cm.pelvis.body_frame()).rotation().matrix()
        nq, nv = cm.nq, cm.nv
        self._nq = nq
        self._inputs = {}
        for name, n in (("joint_position_measured", cv.NUM_CONTROLLED),
                        ("joint_velocity_estimated", cv.NUM_CONTROLLED),
                        ("imu_orientation", 4), ("imu_angular_velocity", 3),
                        ("support_state", 2), ("qdd_optimized", nv)):
            self._inputs[name] = self.DeclareVectorInputPort(name, n)
        self._wrench_in = [self.DeclareVectorInputPort(f"foot_wrench_{f}", 6)
                           for f in ("left", "right")]
        x0 = cm.default_state()
        self._x = self.DeclareDiscreteState(x0)
        self._anchors = self.DeclareDiscreteState(np.zeros(24))
        # [initialized, left active, right active, left loaded, right
        # loaded] (active: in the pelvis estimate; loaded: the force gate)
        self._flags = self.DeclareDiscreteState(5)
        # Low-passed sole normals (world axes) and the ticks each sole has
        # been still and loaded, for the rest check.
        self._rest = self.DeclareDiscreteState(10)
        self._a_rest = 1.0 - math.exp(-self._dt / config.rest_filter_s)
        self._rest_ticks = max(1, round(config.rest_filter_s / self._dt))
        self._timeout_ticks = max(1, round(config.rest_timeout_s / self._dt))
        self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0, self._update)
        self.DeclareStateOutputPort("state_estimated", self._x)
        self.K_joint, self.K_base = self._Kj, self._Kb
        # Per-tick constants and buffers.
        from pydrake.multibody.tree import JacobianWrtVariable

        self._kV = JacobianWrtVariable.kV
        self._W = cm.plant.world_frame()
        self._corners = np.ascontiguousarray(SOLE_CORNERS)
        self._q_buf = np.zeros(nq)
        self._q_buf[cm.base_q] = 1.0
        self._alpha = 1.0 - math.exp(-2 * math.pi * config.attitude_filter_hz
                                     * self._dt)
        self._ports = [self._inputs[n] for n in (
            "joint_position_measured", "joint_velocity_estimated",
            "imu_orientation", "imu_angular_velocity", "support_state",
            "qdd_optimized")]

    def _corners_in_pelvis(self, q_joints):
        """(8, 3) contact corners in the pelvis frame, and the (24, 30)
        corner Jacobian w.r.t. the joint velocities (pelvis frame)."""
        p, ctx, cm = self._plant, self._ctx, self._cm
        q = self._q_buf              # base at the identity, set once
        q[cm.qi] = q_joints
        p.SetPositions(ctx, q)
        pts = np.empty((8, 3))
        J = np.empty((24, len(cm.vi)))
        W, kV, corners = self._W, self._kV, self._corners
        for k in range(2):
            fb = cm.sole_body[k]
            X = fb.CalcPoseInWorld(ctx)
            pts[4 * k:4 * k + 4] = (X.rotation().matrix() @ corners).T \
                + X.translation()
            J[12 * k:12 * k + 12] = p.CalcJacobianTranslationalVelocity(
                ctx, kV, fb, corners, W, W)[:, cm.vi]
        return pts, J

    def _update(self, context, ds):
        cfg, cm = self._cfg, self._cm
        qj, vj_meas, imu_q, imu_w, support, u = (
            p.Eval(context) for p in self._ports)
        x_prev = context.get_discrete_state(self._x).get_value()
        anchors = context.get_discrete_state(
            self._anchors).get_value().reshape(8, 3).copy()
        flags = context.get_discrete_state(self._flags).get_value().copy()
        R_ahrs = quat_to_rot(imu_q) @ self._R_PA.T
        w_gyro = R_ahrs @ (self._R_PA @ imu_w)
        if flags[0] == 0.0 or not cfg.attitude_filter_hz > 0:
            R_WP = R_ahrs
        else:
            R_prev = quat_to_rot(x_prev[cm.base_q:cm.base_q + 4])
            R_WP = attitude_filter_step(R_prev, w_gyro, R_ahrs, self._dt,
                                        self._alpha)
        p_P, J_P = self._corners_in_pelvis(qj)   # pelvis frame
        p_rel = p_P @ R_WP.T                      # world axes, from pelvis
        active = support > 0.0
        rest = context.get_discrete_state(self._rest).get_value().copy()
        still = np.ones(2, bool)
        if cfg.contact_force_on_n > 0 and cfg.rest_rate_rad_s > 0:
            n = sole_normals(p_rel)
            n_f = rest[0:6]
            n_f = n if flags[0] == 0.0 else n_f + self._a_rest * (n - n_f)
            still = (np.linalg.norm((n - n_f).reshape(2, 3), axis=1)
                     < cfg.rest_rate_rad_s * cfg.rest_filter_s)
            rest[0:6] = n_f
        loaded, rest[6:10] = self._force_gate(context, flags[3:5], still,
                                              rest[6:10])
        ds.set_value(self._rest, rest)
        flags[3:5] = loaded
        if (active & loaded).any():
            active = active & loaded
        if flags[0] == 0.0:
            # Start-up: soles level on the ground, pelvis above xy.
            soles = p_rel[active.repeat(4)] if active.any() else p_rel
            pelvis = np.array([self._xy[0], self._xy[1],
                               self._ground - np.mean(soles[:, 2])])
            anchors = pelvis + p_rel
            flags[0] = 1.0
        else:
            pelvis = x_prev[cm.base_q + 4:cm.base_q + 7]
            pelvis = self._pelvis_from_anchors(anchors, p_rel, flags[1:3],
                                               pelvis)
            for k in range(2):
                if active[k] and not flags[1 + k]:   # heel-strike: re-latch
                    anchors[4 * k:4 * k + 4] = latch_corners(
                        pelvis, p_rel[4 * k:4 * k + 4],
                        cfg.level_latch_max_m)
        flags[1:3] = active
        pelvis = self._pelvis_from_anchors(anchors, p_rel, active, pelvis)
        # Velocities (eqs. 3.28-3.29), process input = last QP qdd.
        u = np.where(np.isfinite(u), u, 0.0)
        v_prev = x_prev[self._nq:]
        if not np.all(np.isfinite(v_prev)):
            v_prev = np.zeros_like(v_prev)
        dt = self._dt
        v = np.empty_like(v_prev)
        vj = kalman_step(v_prev[cm.vi], u[cm.vi],
                         vj_meas, dt, self._Kj)
        v[cm.vi] = vj
        w_meas = w_gyro
        v[0:3] = kalman_step(v_prev[0:3], u[0:3], w_meas, dt, self._Kb)
        if active.any():
            idx = np.repeat(active, 4)
            v_lin = pelvis_velocity_from_contacts(
                v[0:3], p_rel[idx], R_WP,
                J_P[np.repeat(idx, 3)], vj)
            v[3:6] = kalman_step(v_prev[3:6], u[3:6], v_lin, dt, self._Kb)
        else:
            v[3:6] = v_prev[3:6] + dt * u[3:6]
        x = np.zeros_like(x_prev)
        q_wxyz = _rot_to_quat(R_WP)
        x[cm.base_q:cm.base_q + 4] = q_wxyz
        x[cm.base_q + 4:cm.base_q + 7] = pelvis
        x[cm.qi] = qj
        x[self._nq:] = v
        if self._nan_window is not None:
            t0, t1 = self._nan_window
            if t0 <= context.get_time() < t1:
                x[cm.qi[0]] = np.nan
        ds.set_value(self._x, x)
        ds.set_value(self._anchors, anchors.reshape(-1))
        ds.set_value(self._flags, flags)

    def _force_gate(self, context, loaded_prev, still=(True, True),
                    counts=(0, 0, 0, 0)):
        """Per foot: is it on?  On: its F/T normal force above
        ``contact_force_on_n`` with the sole still, without a break, for
        the rest check's time constant, or above it for
        ``rest_timeout_s`` still or not; once on, while above
        ``contact_force_off_n``.  ``counts``: the ticks each sole has
        been [still and loaded (2), loaded (2)].  Returns (on (2,) bool,
        the updated counts).  All on when the gate is off or a wrench
        port is not connected; a NaN wrench counts as off.  The rest
        count waits a whole time constant because a sole that has only
        just started to turn has not yet pulled away from its
        low-pass."""
        cfg = self._cfg
        out = np.ones(2, bool)
        counts = np.array(counts, float)
        if not cfg.contact_force_on_n > 0:
            return out, counts
        need = self._rest_ticks if cfg.rest_rate_rad_s > 0 else 1
        for k, port in enumerate(self._wrench_in):
            if not port.HasValue(context):
                return np.ones(2, bool), counts
            fz = float(port.Eval(context)[5])
            if not math.isfinite(fz):
                out[k] = False
                counts[k] = counts[2 + k] = 0
            elif loaded_prev[k] > 0:
                out[k] = fz >= cfg.contact_force_off_n
            else:
                load = fz > cfg.contact_force_on_n
                counts[k] = counts[k] + 1 if load and still[k] else 0
                counts[2 + k] = counts[2 + k] + 1 if load else 0
                out[k] = (counts[k] >= need
                          or counts[2 + k] >= self._timeout_ticks)
        return out, counts

    @staticmethod
    def _pelvis_from_anchors(anchors, p_rel, active, fallback):
        """Eq. 3.27 (translation): mean over active corners."""
        a0, a1 = bool(active[0]), bool(active[1])
        if a0 and a1:
            return (anchors - p_rel).sum(axis=0) / 8
        if not (a0 or a1):
            return np.asarray(fallback, float)
        s = slice(0, 4) if a0 else slice(4, 8)
        return (anchors[s] - p_rel[s]).sum(axis=0) / 4


def _rot_to_quat(R):
    """Rotation matrix -> unit quaternion wxyz (w >= 0)."""
    q = RotationMatrix(R).ToQuaternion()
    out = np.array([q.w(), q.x(), q.y(), q.z()])
    return out if out[0] >= 0 else -out
