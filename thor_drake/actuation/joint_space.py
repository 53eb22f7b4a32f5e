"""Joint-space layer on the motor controllers (Sec. 2.3.4, 2.4.3, 3.6.1).

Three vectorized discrete LeafSystems over the 12 leg joints (slot i <->
``conventions.LEG_JOINTS[i]``), all at the force-loop rate so that the
motor-controller diagram has a single rate and linearizes with Drake:

:class:`JointImpedanceController` (AutoDiff-capable)
    Joint setpoints -> actuator force setpoints.  ``damping="joint"``:
    tau_d = K (q_d - q) + B (gamma qdot_d - qdot) + tau_ff, f_d = J^-T tau_d
    (eqs. 2.20, 2.21; gamma = 1 is eq. 2.20, gamma < 1 the bias of eq.
    3.25).  ``damping="actuator"``: f_d = J^-T (K (q_d - q) + tau_ff) +
    b_l (gamma J qdot_d - ldot) (eq. 3.26, b_l = 10000 N s/m, gamma =
    0.625).  Setpoints outside the joint limits are clamped and counted;
    non-finite setpoints are rejected (the last good value is held) and
    counted, so they never reach the actuators.
:class:`JointStateEstimator` (AutoDiff-capable)
    Raw sensors -> joint state: actuator velocity from load-cell and
    motor-encoder derivatives (eq. 2.13, derivative filter D(s) with a
    50 Hz corner), joint velocity qdot = J^-1 ldot (eq. 2.14), joint torque
    tau = J^T f (eq. 2.3), the encoder offset C of eq. 2.12 found at
    start-up from the absolute joint encoders.  Also outputs the filtered
    derivative of the absolute encoders (Fig. 2.14's comparison and Sec.
    3.6.2's alternative).
:class:`AbsoluteJointEncoders` (float)
    15-bit absolute joint encoders (Sec. 2.3.4) sampled at the same rate.
"""


import math
from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import AutoDiffXd, ExtractValue
from pydrake.systems.framework import BasicVector_, LeafSystem, LeafSystem_
from pydrake.systems.scalar_conversion import TemplateSystem

from thor_drake import conventions as cv
from thor_drake.actuation.mechanisms import make_leg_actuation
from thor_drake.errors import ThorInputError

N = len(cv.LEG_JOINTS)  # 12
_SCALARS = (float, AutoDiffXd)

SPRING_STIFFNESS = 655e3    # N/m, Table 2.2
BALL_SCREW_PITCH = 2e-3     # m, Table 2.2 (gamma of eq. 2.12)
PULLEY_RATIO = 3.0          # Table 2.2 (b)


@dataclass
class JointImpedanceConfig:
    """Joint impedance on the motor controllers.

    Attributes:
        rate_hz: update rate (the force-loop rate, 2 kHz).
        damping: "joint" (eq. 2.20 / 3.25: B acts on joint velocity) or
            "actuator" (eq. 3.26: b_l acts on actuator velocity; the
            ``joint_damping`` port is then unused).
        gamma: velocity-setpoint bias of eqs. 3.25/3.26 in [0, 1]; 1 gives
            eq. 2.20, 0.625 is the hardware value of Sec. 3.6.1.
        actuator_damping: b_l of eq. 3.26 (N s/m; 10000, Sec. 3.6.1).
    """
    rate_hz: float = 2000.0
    damping: str = "joint"
    gamma: float = 1.0
    actuator_damping: float = 10000.0

    def validate(self):
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ThorInputError(
                f"joint impedance rate_hz must be positive, got "
                f"{self.rate_hz}")
        if self.damping not in ("joint", "actuator"):
            raise ThorInputError("joint impedance damping must be 'joint' "
                                 f"or 'actuator', got {self.damping!r}")
        if not 0.0 <= self.gamma <= 1.0:
            raise ThorInputError(
                f"joint impedance gamma must be in [0, 1], got {self.gamma}")
        if not (math.isfinite(self.actuator_damping) and
                self.actuator_damping >= 0):
            raise ThorInputError("joint impedance actuator_damping must be "
                                 f">= 0, got {self.actuator_damping}")


def _values(x):
    x = np.asarray(x)
    if x.dtype == object:
        return ExtractValue(x).reshape(x.shape)
    return x.astype(float)


def _leg_limits():
    from thor_drake.model import joint_limits

    return joint_limits(cv.LEG_JOINTS)


SETPOINTS = ("joint_position_desired", "joint_velocity_desired",
             "joint_torque_feedforward", "joint_stiffness", "joint_damping")


@TemplateSystem.define("JointImpedanceController_",
                       T_list=_SCALARS)
def JointImpedanceController_(T):

    class Impl(LeafSystem_[T]):
        """Cascaded joint impedance -> actuator forces (12 leg joints).

        .. pydrake_system::

            name: JointImpedanceController
            input_ports:
            - joint_position_desired
            - joint_velocity_desired
            - joint_torque_feedforward
            - joint_stiffness
            - joint_damping
            - joint_position
            - joint_velocity
            - actuator_velocity
            output_ports:
            - force_desired
            - setpoints_clamped
            - setpoints_rejected

        Setpoints are sampled into discrete state each tick (sanitised:
        position clamped to the joint range, non-finite entries replaced by
        the last good value); ``force_desired`` is computed from that state
        and the current measurements (direct feedthrough of the joint and
        actuator measurements only).
        """

        def _construct(self, config=None, geometry=None, limits=None,
                       converter=None):
            LeafSystem_[T].__init__(self, converter)
            config = JointImpedanceConfig() if config is None else config
            config.validate()
            self._config = config
            self._geometry = make_leg_actuation() if geometry is None \
                else geometry
            self._limits = _leg_limits() if limits is None else limits
            self._lo = np.asarray(self._limits[0], float)
            self._hi = np.asarray(self._limits[1], float)
            self._float = T is float
            self._setpoints = [self.DeclareVectorInputPort(name, N)
                               for name in SETPOINTS]
            self._q = self.DeclareVectorInputPort("joint_position", N)
            self._v = self.DeclareVectorInputPort("joint_velocity", N)
            self._ldot = self.DeclareVectorInputPort("actuator_velocity", N)
            q0 = np.clip(np.zeros(N), self._lo, self._hi)
            init = np.concatenate([q0, np.zeros(4 * N)])
            self._sp = self.DeclareDiscreteState(
                BasicVector_[T](init.tolist()))
            self._counts = self.DeclareDiscreteState(2)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=1.0 / config.rate_hz, offset_sec=0.0,
                update=self._update)
            self.DeclareVectorOutputPort(
                "force_desired", BasicVector_[T](N), self._calc_force,
                prerequisites_of_calc={
                    self.xd_ticket(),
                    self.input_port_ticket(self._q.get_index()),
                    self.input_port_ticket(self._v.get_index()),
                    self.input_port_ticket(self._ldot.get_index())})
            self.DeclareVectorOutputPort(
                "setpoints_clamped", BasicVector_[T](1),
                lambda c, o: o.SetFromVector(
                    c.get_discrete_state(self._counts).CopyToVector()[:1]),
                prerequisites_of_calc={self.xd_ticket()})
            self.DeclareVectorOutputPort(
                "setpoints_rejected", BasicVector_[T](1),
                lambda c, o: o.SetFromVector(
                    c.get_discrete_state(self._counts).CopyToVector()[1:]),
                prerequisites_of_calc={self.xd_ticket()})

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._config, other._geometry,
                            other._limits, converter=converter)

        @property
        def config(self):
            return self._config

        def set_setpoints(self, context, *, q_d, v_d=None, tau_ff=None,
                          stiffness=None, damping=None):
            """Sets the held setpoints (e.g. the initial posture)."""
            z = np.zeros(N)
            sp = np.concatenate([q_d, z if v_d is None else v_d,
                                 z if tau_ff is None else tau_ff,
                                 z if stiffness is None else stiffness,
                                 z if damping is None else damping])
            context.SetDiscreteState(self._sp, sp)

        def _update(self, context, ds):
            if self._float:
                X = np.concatenate([np.asarray(port.Eval(context))
                                    for port in self._setpoints])
                # All finite and the gains >= 0: only the position clamp
                # can apply (the loop below gives the same result).
                if np.isfinite(X).all() and not (X[3 * N:] < 0).any():
                    q = X[:N]
                    over, under = q > self._hi, q < self._lo
                    if not (over.any() or under.any()):
                        ds.set_value(self._sp, X)
                        return
            last = context.get_discrete_state(self._sp).CopyToVector()
            counts = context.get_discrete_state(self._counts).CopyToVector()
            new = []
            clamped = rejected = 0
            for k, port in enumerate(self._setpoints):
                x = np.asarray(port.Eval(context))
                xv = _values(x)
                bad = ~np.isfinite(xv)
                if k >= 3:  # gains must be >= 0
                    bad |= xv < 0
                if bad.any():
                    rejected += int(np.count_nonzero(bad))
                    x = np.where(bad, last[k * N:(k + 1) * N], x)
                    xv = np.where(bad, _values(last[k * N:(k + 1) * N]), xv)
                if k == 0:
                    over, under = xv > self._hi, xv < self._lo
                    if over.any() or under.any():
                        clamped += int(np.count_nonzero(over | under))
                        x = np.where(over, self._hi, np.where(
                            under, self._lo, x))
                new.append(x)
            ds.set_value(self._sp, np.concatenate(new))
            if clamped or rejected:
                ds.set_value(self._counts, counts + np.array(
                    [clamped, rejected], dtype=float))

        def _calc_force(self, context, out):
            sp = context.get_discrete_state(self._sp).CopyToVector()
            q_d, v_d, ff, k, b = (sp[i * N:(i + 1) * N] for i in range(5))
            q = np.asarray(self._q.Eval(context))
            v = np.asarray(self._v.Eval(context))
            g = self._config.gamma
            if self._config.damping == "joint":
                tau = k * (q_d - q) + b * (g * v_d - v) + ff  # (eq. 3.25)
                f = self._geometry.forces_from_torques(q, tau)  # (eq. 2.21)
            else:
                tau = k * (q_d - q) + ff
                ldot = np.asarray(self._ldot.Eval(context))
                ldot_d = self._geometry.jacobian(q) @ v_d
                f = self._geometry.forces_from_torques(q, tau) + \
                    self._config.actuator_damping * (g * ldot_d - ldot)
                # (eq. 3.26)
            out.SetFromVector(f)

    return Impl


JointImpedanceController = JointImpedanceController_[None]


@dataclass
class JointEstimatorConfig:
    """Joint state estimation on the motor controllers (Sec. 2.3.4).

    Attributes:
        rate_hz: update rate (the force-loop rate, 2 kHz).
        derivative_corner_hz: corner of D(s) = s w_c / (s + w_c) (50 Hz).
        spring_stiffness: k_S (N/m; Table 2.2).
        ball_screw_pitch: gamma (m; Table 2.2).
        pulley_ratio: b (Table 2.2).
    """
    rate_hz: float = 2000.0
    derivative_corner_hz: float = 50.0
    spring_stiffness: float = SPRING_STIFFNESS
    ball_screw_pitch: float = BALL_SCREW_PITCH
    pulley_ratio: float = PULLEY_RATIO

    def validate(self):
        for name in ("rate_hz", "derivative_corner_hz", "spring_stiffness",
                     "ball_screw_pitch", "pulley_ratio"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ThorInputError(
                    f"joint estimator {name} must be positive, got {value}")
        if self.derivative_corner_hz >= 0.5 * self.rate_hz:
            raise ThorInputError("joint estimator derivative_corner_hz must "
                                 "be below Nyquist")


def derivative_filter(corner_hz: float, period: float):
    """Tustin discretisation of D(s) = s w_c / (s + w_c) (Sec. 2.3.4):
    y_k = a y_{k-1} + c (u_k - u_{k-1})."""
    w = 2 * np.pi * corner_hz
    a = (2 - w * period) / (2 + w * period)
    c = 2 * w / (2 + w * period)
    return a, c


@TemplateSystem.define("JointStateEstimator_", T_list=_SCALARS)
def JointStateEstimator_(T):

    class Impl(LeafSystem_[T]):
        """Joint state from load cells, motor encoders and joint encoders.

        .. pydrake_system::

            name: JointStateEstimator
            input_ports:
            - load_cell_force
            - motor_angle
            - joint_position_measured
            output_ports:
            - joint_velocity_estimated
            - joint_torque_estimated
            - actuator_velocity_estimated
            - actuator_length_estimated
            - joint_velocity_encoder

        Discrete state: last inputs (f, theta, q), filtered derivatives
        (fdot, thetadot, qdot_encoder), the offset C (eq. 2.12) and an
        initialised flag.  On the first tick C is set from the absolute
        encoders: C = l(q) + f / k_S - gamma theta / (2 pi b) (eqs. 2.1,
        2.11, 2.12), and the derivatives start at zero.
        """

        def _construct(self, config=None, geometry=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            config = JointEstimatorConfig() if config is None else config
            config.validate()
            self._config = config
            self._geometry = make_leg_actuation() if geometry is None \
                else geometry
            period = 1.0 / config.rate_hz
            self._a, self._c = derivative_filter(
                config.derivative_corner_hz, period)
            self._screw = config.ball_screw_pitch / (
                2 * np.pi * config.pulley_ratio)       # (eq. 2.12)
            self._f = self.DeclareVectorInputPort("load_cell_force", N)
            self._th = self.DeclareVectorInputPort("motor_angle", N)
            self._qm = self.DeclareVectorInputPort(
                "joint_position_measured", N)
            # [f, theta, q, fdot, thetadot, qdot_enc, C, init]
            self._x = self.DeclareDiscreteState(
                BasicVector_[T](np.zeros(7 * N + 1).tolist()))
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=period, offset_sec=0.0, update=self._update)
            dep = {self.xd_ticket()}
            for name, calc in (
                    ("joint_velocity_estimated", self._calc_qdot),
                    ("joint_torque_estimated", self._calc_tau),
                    ("actuator_velocity_estimated", self._calc_ldot),
                    ("actuator_length_estimated", self._calc_l),
                    ("joint_velocity_encoder", self._calc_qdot_enc)):
                self.DeclareVectorOutputPort(name, BasicVector_[T](N), calc,
                                             prerequisites_of_calc=dep)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._config, other._geometry,
                            converter=converter)

        def _parts(self, context):
            x = context.get_discrete_state(self._x).CopyToVector()
            return [x[i * N:(i + 1) * N] for i in range(7)] + [x[7 * N]]

        def _update(self, context, ds):
            f_prev, th_prev, q_prev, fd, thd, qd, C, init = \
                self._parts(context)
            f = np.asarray(self._f.Eval(context))
            th = np.asarray(self._th.Eval(context))
            q = np.asarray(self._qm.Eval(context))
            if _values(np.array([init]))[0] < 0.5:
                k_s = self._config.spring_stiffness
                C = np.asarray(self._geometry.lengths(q)) + f / k_s - \
                    self._screw * th
                fd = thd = qd = np.zeros(N)
            else:
                a, c = self._a, self._c
                fd = a * fd + c * (f - f_prev)
                thd = a * thd + c * (th - th_prev)
                qd = a * qd + c * (q - q_prev)
            ds.set_value(self._x, np.concatenate(
                [f, th, q, fd, thd, qd, C, [1.0]]))

        def _ldot(self, context):
            _, _, _, fd, thd, _, _, _ = self._parts(context)
            # (eq. 2.13)
            return -fd / self._config.spring_stiffness + self._screw * thd

        def _calc_ldot(self, context, out):
            out.SetFromVector(self._ldot(context))

        def _calc_qdot(self, context, out):
            q = self._parts(context)[2]
            out.SetFromVector(  # (eq. 2.14)
                self._geometry.joint_velocities_from_actuator_velocities(
                    q, self._ldot(context)))

        def _calc_tau(self, context, out):
            f, _, q = self._parts(context)[:3]
            out.SetFromVector(self._geometry.torques_from_forces(q, f))

        def _calc_l(self, context, out):
            f, th, _, _, _, _, C, _ = self._parts(context)
            # (eqs. 2.1, 2.11, 2.12)
            out.SetFromVector(-f / self._config.spring_stiffness +
                              self._screw * th + C)

        def _calc_qdot_enc(self, context, out):
            out.SetFromVector(self._parts(context)[5])

    return Impl


JointStateEstimator = JointStateEstimator_[None]


class AbsoluteJointEncoders(LeafSystem):
    """Absolute joint encoders: q quantized to 2 pi / 2^bits, sampled.

    Input ``joint_state`` ([q; v] of the joints); output
    ``joint_position_measured``.
    """

    def __init__(self, *, num_joints: int = N, bits: int = 15,
                 rate_hz: float = 2000.0):
        super().__init__()
        if not 2 <= bits <= 32:
            raise ThorInputError(f"encoder bits must be in [2, 32], got "
                                 f"{bits}")
        self._n = num_joints
        self._res = 2 * np.pi / 2 ** bits
        self._in = self.DeclareVectorInputPort("joint_state", 2 * num_joints)
        self._x = self.DeclareDiscreteState(num_joints)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / rate_hz, 0.0,
                                                self._update)
        self.DeclareStateOutputPort("joint_position_measured", self._x)

    def _update(self, context, ds):
        q = self._in.Eval(context)[:self._n]
        ds.set_value(self._x, np.round(q / self._res) * self._res)
