"""Linear series-elastic actuators of the THOR legs and their force loop.

Two vectorized, AutoDiff-convertible discrete LeafSystems (dissertation
Hopkins 2014, Sec. 2.3.4, 2.4, 3.6.1):

* :class:`SeaBank` -- the plant: N forced mass-spring-dampers (Fig. 2.5,
  eq. 2.16) driven by motor current, with transmission friction, current
  and speed saturation, a load cell and a motor encoder.
* :class:`SeaForceController` -- the force loop of Fig. 2.7: PID (eq. 2.17)
  with unity feedforward, a notch (eq. 2.18), a disturbance observer around
  the open-loop nominal plant with the Butterworth Q_d (eq. 2.19), a current
  limit with the 95 % DOB guard and integrator anti-windup.

Both run at ``rate_hz`` (2 kHz default).  Friction, quantization, noise and
saturation are switchable (``SeaConfig.linearizable()``) so that Drake's
``Linearize`` sees a smooth, deterministic system.  See docs/sea.md.
"""

import dataclasses
from typing import Optional
import math
from dataclasses import dataclass

import numpy as np
import scipy.signal
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, ExtractValue
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector_, LeafSystem_, ValueProducer
from pydrake.systems.scalar_conversion import TemplateSystem

from thor_drake import conventions
from thor_drake.actuation.mechanisms import ACTUATOR_MAX_SPEED_M_S
from thor_drake.errors import ThorInputError

NUM_LEG_SEAS = len(conventions.LEG_JOINTS)  # 12
#: Scalar types: float and AutoDiffXd (Linearize); symbolic is not offered
#: because friction/guards branch on values.
_SCALARS = (float, AutoDiffXd)

# Table 2.3 (empirical column) and Table 2.2.
EMPIRICAL_OMEGA_N_HZ = 7.08   # Table 2.3
EMPIRICAL_ZETA = 0.27         # Table 2.3
EMPIRICAL_K_F = 226.6         # N/A, Table 2.3
SPRING_STIFFNESS = 655e3      # N/m (655 N/mm), Table 2.2
BALL_SCREW_PITCH = 2e-3       # m, Table 2.2 (gamma)
PULLEY_RATIO = 3.0            # Table 2.2 (b)
HIP_NOTCH_HZ = 249.0          # Sec. 2.4.2 (eq. 2.18)
ANKLE_NOTCH_HZ = 340.0        # Sec. 2.4.2 (eq. 2.18)


def leg_notch_frequencies() -> tuple:
    """Notch frequency per leg SEA slot (conventions.LEG_JOINTS order).

    Hip yaw/roll: 249 Hz, ankle pitch/roll: 340 Hz (Sec. 2.4.2).  The
    dissertation names only "hip" and "ankle"; the serial hip-pitch and
    knee SEAs are the same linear actuator mounted on the thigh and share
    the hip-pitch/knee motor controller, so we give them the hip value,
    249 Hz (also the conservative choice: the lower notch costs more phase
    at the ~45 Hz crossover, see docs/sea.md).
    """
    out = []
    for name in conventions.LEG_JOINTS:
        out.append(ANKLE_NOTCH_HZ if "ankle" in name else HIP_NOTCH_HZ)
    return tuple(out)


def _require_positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value)
            and value > 0):
        raise ThorInputError(f"{name} must be a positive finite number, "
                             f"got {value!r}")


def _require_nonnegative(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value)
            and value >= 0):
        raise ThorInputError(f"{name} must be a non-negative finite number, "
                             f"got {value!r}")


@dataclass
class SeaConfig:
    """Physical parameters of the SEA bank.  SI units throughout.

    Args:
        num_actuators: N (12 = the leg SEAs, slot i <-> LEG_JOINTS[i]).
        rate_hz: update rate [Hz] of the motor controller (2 kHz: >= 1 kHz
            so the 249/340 Hz notches fit below Nyquist, and a whole multiple
            of the 400 Hz sysid sampling and the 500 Hz bus).
        spring_stiffness: k_S [N/m], Table 2.2 (655 N/mm).
        omega_n_hz: locked-end natural frequency [Hz], Table 2.3
            empirical column.  M_EQ = k_S / omega_n^2 and
            b_M = 2 zeta sqrt(k_S M_EQ) follow.
        zeta: locked-end damping ratio [-], Table 2.3 empirical column.
        k_f: motor force constant [N/A], Table 2.3 empirical column.
        friction_enabled: transmission friction on the motor-side mass.
        static_friction: breakaway force [N] (Sec. 3.6.1: ~200 N stiction).
        coulomb_friction: kinetic force [N] at speed.
        stribeck_velocity: v_s [m/s] of the smooth band: kinetic friction is
            F_c + (F_s - F_c) exp(-(v/v_s)^2), so it falls continuously from
            the breakaway value at rest to Coulomb above a few v_s.
        saturation_enabled: clamp the motor current at ``current_limit``.
        current_limit: amplifier limit [A] (+-10 A, Sec. 2.4.2).
        speed_limit_enabled: clamp the motor-side velocity at ``max_speed``.
        max_speed: motor/ball-screw speed saturation: the motor-side
            velocity ldot_M is clamped at +-max_speed [m/s] each step
            (0.2 m/s, the THOR SEA's linear speed, Sec. 2.3.1 with Table
            2.2; 18,000 rpm at the motor through the 2 mm pitch and 3:1
            pulley).  An ideal saturation (the amplifier out of voltage
            against the back-EMF): the motor cannot follow a faster joint,
            so the spring takes up the difference.
        quantization_enabled: 12-bit load-cell ADC and encoder counts.
        noise_enabled: additive Gaussian load-cell noise on.
        load_cell_noise_rms: that noise [N RMS]; seeded by ``seed``
            (counter-based Philox RNG, the step counter is discrete state,
            so runs are reproducible).
        load_cell_full_scale: +-4450 N (Futek LCM-200, 1000 lbf).
        adc_bits: 12 (Sec. 2.3.2).
        encoder_counts_per_rev: 8192 counts per motor revolution (assumed:
            2048-line quadrature encoder x4).
        ball_screw_pitch: gamma [m], eq. 2.12 / Table 2.2.
        pulley_ratio: b [-], eq. 2.12 / Table 2.2.
        encoder_offset: C [m] of eq. 2.12: theta = 2 pi b (l_M - C) / gamma.
        seed: seed of the load-cell noise of a standalone SeaBank (in a
            scenario, ``random_seed`` seeds it and this is ignored).
        discretisation: motor-side integrator with F and l(q) held over the
            step.  "symplectic_euler" (default): velocity first, position
            with the new velocity; coupled to a joint load integrated the
            same way the whole system is symplectic Euler, so energy stays
            bounded (0.2 % over 5 s in tests/test_sea.py).  "zoh": exact
            zero-order hold of the motor side alone; as a staggered scheme
            it dissipates (79 % of a pendulum swing's energy in 5 s), so it
            is kept only for comparison.
    """

    num_actuators: int = NUM_LEG_SEAS
    rate_hz: float = 2000.0
    spring_stiffness: float = SPRING_STIFFNESS
    omega_n_hz: float = EMPIRICAL_OMEGA_N_HZ
    zeta: float = EMPIRICAL_ZETA
    k_f: float = EMPIRICAL_K_F
    friction_enabled: bool = True
    static_friction: float = 200.0
    coulomb_friction: float = 150.0
    stribeck_velocity: float = 1e-3
    saturation_enabled: bool = True
    current_limit: float = 10.0
    speed_limit_enabled: bool = True
    max_speed: float = ACTUATOR_MAX_SPEED_M_S
    quantization_enabled: bool = True
    noise_enabled: bool = True
    load_cell_noise_rms: float = 2.0
    load_cell_full_scale: float = 4450.0
    adc_bits: int = 12
    encoder_counts_per_rev: int = 8192
    ball_screw_pitch: float = BALL_SCREW_PITCH
    pulley_ratio: float = PULLEY_RATIO
    encoder_offset: float = 0.0
    seed: int = 0
    discretisation: str = "symplectic_euler"

    @property
    def time_step(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def omega_n(self) -> float:
        return 2 * math.pi * self.omega_n_hz

    @property
    def mass(self) -> float:
        """M_EQ [kg] = k_S / omega_n^2 (Table 2.3)."""
        return self.spring_stiffness / self.omega_n ** 2

    @property
    def damping(self) -> float:
        """b_M [N s/m] = 2 zeta sqrt(k_S M_EQ) (Table 2.3)."""
        return 2 * self.zeta * math.sqrt(self.spring_stiffness * self.mass)

    @property
    def load_cell_lsb(self) -> float:
        """ADC step [N]: 2 * 4450 / 2^12 = 2.17 N."""
        return 2 * self.load_cell_full_scale / 2 ** self.adc_bits

    def linearizable(self) -> "SeaConfig":
        """Copy with every nonsmooth or random feature off."""
        return dataclasses.replace(
            self, friction_enabled=False, saturation_enabled=False,
            speed_limit_enabled=False, quantization_enabled=False,
            noise_enabled=False)

    def validate(self) -> None:
        if not (isinstance(self.num_actuators, int)
                and self.num_actuators >= 1):
            raise ThorInputError(
                f"SeaConfig.num_actuators must be a positive integer, got "
                f"{self.num_actuators!r}")
        for name in ("rate_hz", "spring_stiffness", "omega_n_hz", "k_f",
                     "current_limit", "load_cell_full_scale",
                     "ball_screw_pitch", "pulley_ratio",
                     "stribeck_velocity", "max_speed"):
            _require_positive(f"SeaConfig.{name}", getattr(self, name))
        for name in ("zeta", "static_friction", "coulomb_friction",
                     "load_cell_noise_rms"):
            _require_nonnegative(f"SeaConfig.{name}", getattr(self, name))
        if self.coulomb_friction > self.static_friction:
            raise ThorInputError(
                "SeaConfig.coulomb_friction must not exceed static_friction")
        if self.discretisation not in ("zoh", "symplectic_euler"):
            raise ThorInputError(
                "SeaConfig.discretisation must be 'zoh' or "
                f"'symplectic_euler', got {self.discretisation!r}")
        if not (isinstance(self.adc_bits, int) and self.adc_bits >= 1):
            raise ThorInputError("SeaConfig.adc_bits must be a positive int")
        if not (isinstance(self.encoder_counts_per_rev, int)
                and self.encoder_counts_per_rev >= 1):
            raise ThorInputError(
                "SeaConfig.encoder_counts_per_rev must be a positive int")


@dataclass
class SeaForceControllerConfig:
    """Force-loop parameters (Sec. 2.4.2).  SI units: A/N, not mA/N.

    Args:
        num_actuators: N.
        rate_hz: update rate [Hz]; must match the SeaBank.
        kp: 0.030 A/N (30 mA/N, eq. 2.17).
        ki: 0.002 A/(N s) (2 mA/(N s), eq. 2.17).
        kd: 0.00025 A s/N (0.25 mA s/N, eq. 2.17).  These are the defaults
            of the ``gains`` input port; a connected port overrides them at
            run time without touching any filter or DOB state.
        derivative_cutoff_hz: omega_c of the derivative filter (50 Hz).
        feedforward_enabled: unity feedforward f_d / k_f,nominal.
        notch_enabled: the eq. 2.18 notch on feedforward + feedback.
        notch_hz: notch frequency [Hz] per actuator, or one for all (None:
            the leg defaults for N = 12, else 249 Hz for all).
        notch_q: notch quality factor [-].
        dob_enabled: disturbance observer (eq. 2.19).
        dob_cutoff_hz: Q_d Butterworth corner (30 Hz).
        dob_guard_enabled: drop the DOB feedback on any tick where the
            demand with it would exceed ``dob_guard_fraction`` of the limit.
        dob_guard_fraction: that fraction of ``current_limit`` [-] (0.95).
        nominal_omega_n_hz: natural frequency [Hz] of the nominal plant P_n
            (Table 2.3).
        nominal_zeta: damping ratio [-] of P_n (Table 2.3).
        nominal_k_f: force constant [N/A] of P_n (Table 2.3).
        current_limit: +-10 A demand limit.
        anti_windup: conditional integration while the demand saturates.
    """

    num_actuators: int = NUM_LEG_SEAS
    rate_hz: float = 2000.0
    kp: float = 0.030
    ki: float = 0.002
    kd: float = 0.00025
    derivative_cutoff_hz: float = 50.0
    feedforward_enabled: bool = True
    notch_enabled: bool = True
    notch_hz: Optional[list[float]] = None
    notch_q: float = 5.0
    dob_enabled: bool = True
    dob_cutoff_hz: float = 30.0
    dob_guard_enabled: bool = True
    dob_guard_fraction: float = 0.95
    nominal_omega_n_hz: float = EMPIRICAL_OMEGA_N_HZ
    nominal_zeta: float = EMPIRICAL_ZETA
    nominal_k_f: float = EMPIRICAL_K_F
    current_limit: float = 10.0
    anti_windup: bool = True

    @property
    def time_step(self) -> float:
        return 1.0 / self.rate_hz

    def notch_frequencies(self) -> np.ndarray:
        if self.notch_hz is None:
            if self.num_actuators == NUM_LEG_SEAS:
                return np.array(leg_notch_frequencies())
            return np.full(self.num_actuators, HIP_NOTCH_HZ)
        arr = np.atleast_1d(np.asarray(self.notch_hz, dtype=float))
        if arr.size == 1:
            arr = np.full(self.num_actuators, float(arr[0]))
        return arr

    def validate(self) -> None:
        if not (isinstance(self.num_actuators, int)
                and self.num_actuators >= 1):
            raise ThorInputError(
                "SeaForceControllerConfig.num_actuators must be a positive "
                f"integer, got {self.num_actuators!r}")
        _require_positive("SeaForceControllerConfig.rate_hz", self.rate_hz)
        for name in ("kp", "ki", "kd"):
            _require_nonnegative(f"SeaForceControllerConfig.{name}",
                                 getattr(self, name))
        for name in ("derivative_cutoff_hz", "notch_q", "dob_cutoff_hz",
                     "nominal_omega_n_hz", "nominal_k_f", "current_limit"):
            _require_positive(f"SeaForceControllerConfig.{name}",
                              getattr(self, name))
        _require_nonnegative("SeaForceControllerConfig.nominal_zeta",
                             self.nominal_zeta)
        if not (0 < self.dob_guard_fraction <= 1):
            raise ThorInputError(
                "SeaForceControllerConfig.dob_guard_fraction must be in "
                f"(0, 1], got {self.dob_guard_fraction!r}")
        nyq = self.rate_hz / 2
        try:
            notch = self.notch_frequencies()
        except (TypeError, ValueError):
            raise ThorInputError(
                "SeaForceControllerConfig.notch_hz must be numbers, got "
                f"{self.notch_hz!r}") from None
        if notch.shape != (self.num_actuators,):
            raise ThorInputError(
                f"SeaForceControllerConfig.notch_hz needs 1 or "
                f"{self.num_actuators} values, got {notch.size}")
        if self.notch_enabled and not np.all(
                np.isfinite(notch) & (notch > 0) & (notch < nyq)):
            raise ThorInputError(
                f"SeaForceControllerConfig.notch_hz {notch.tolist()} must lie "
                f"in (0, Nyquist = {nyq:g} Hz) at rate_hz {self.rate_hz:g}")
        for name in ("derivative_cutoff_hz", "dob_cutoff_hz"):
            if getattr(self, name) >= nyq:
                raise ThorInputError(
                    f"SeaForceControllerConfig.{name} must be below Nyquist "
                    f"({nyq:g} Hz)")


# --------------------------------------------------------------------------
# Scalar-generic helpers (float or AutoDiffXd object arrays).

def _is_float(T) -> bool:
    return T is float


def _values(x) -> np.ndarray:
    """Float values of a float or AutoDiff array (a float64 array itself,
    not a copy: callers only read it)."""
    x = np.asarray(x)
    if x.dtype == object:
        return ExtractValue(x).reshape(x.shape)
    if x.dtype == np.float64:
        return x
    return x.astype(float)


def _clip(x, limit):
    """Elementwise clip to +-limit; keeps AutoDiff derivatives inside."""
    x = np.asarray(x)
    if x.dtype == np.float64:
        return np.clip(x, -limit, limit)
    v = _values(x)
    return np.where(v > limit, limit, np.where(v < -limit, -limit, x))


def _ad_from(value, grad):
    """Object array of AutoDiffXd from values (n,) and gradient (n, m)."""
    return np.array([AutoDiffXd(value[i], grad[i]) for i in range(len(value))],
                    dtype=object)


class LinearGeometry:
    """l(q) = l0 + diag(r) q: N independent actuators through fixed levers.

    With ``lever_arms = 0`` this is the locked-ends fixture (l fixed at l0).
    Works under AutoDiff.  Units: m, m/rad.
    """

    supports_autodiff = True

    def __init__(self, lever_arms, rest_lengths=None):
        self.lever_arms = np.atleast_1d(np.asarray(lever_arms, dtype=float))
        n = self.lever_arms.size
        self.rest_lengths = (np.zeros(n) if rest_lengths is None else
                             np.atleast_1d(np.asarray(rest_lengths, float)))
        self.num_actuators = n

    def lengths(self, q):
        return self.rest_lengths + self.lever_arms * np.asarray(q)

    def jacobian(self, q):
        return np.diag(self.lever_arms)

    def torques_from_forces(self, q, f):
        return self.jacobian(q).T @ np.asarray(f)


def _geometry_lengths(geometry, q):
    if q.dtype != object or getattr(geometry, "supports_autodiff", False):
        return np.asarray(geometry.lengths(q))
    qv = _values(q)
    J = np.asarray(geometry.jacobian(qv), dtype=float)
    return _ad_from(np.asarray(geometry.lengths(qv), float),
                    J @ ExtractGradient(q))


def _geometry_torques(geometry, q, f):
    """tau = J(q)^T f; under AutoDiff for float-only geometries the q
    derivative of J is taken by central differences (eps 1e-6 rad)."""
    if q.dtype != object or getattr(geometry, "supports_autodiff", False):
        if q.dtype != object and f.dtype != object:
            return np.asarray(geometry.jacobian(q), float).T @ f
        return np.asarray(geometry.jacobian(q)).T @ f
    qv, fv = _values(q), _values(f)
    J = np.asarray(geometry.jacobian(qv), dtype=float)
    n = qv.size
    dtau_dq = np.zeros((J.shape[1], n))
    eps = 1e-6
    for j in range(n):
        dq = np.zeros(n)
        dq[j] = eps
        Jp = np.asarray(geometry.jacobian(qv + dq), float)
        Jm = np.asarray(geometry.jacobian(qv - dq), float)
        dtau_dq[:, j] = (Jp - Jm).T @ fv / (2 * eps)
    gq = ExtractGradient(q)
    gf = ExtractGradient(f) if f.dtype == object else np.zeros(
        (fv.size, gq.shape[1]))
    if gf.shape[1] != gq.shape[1]:  # one of them had no derivatives
        m = max(gf.shape[1], gq.shape[1])
        gq = np.pad(gq, ((0, 0), (0, m - gq.shape[1])))
        gf = np.pad(gf, ((0, 0), (0, m - gf.shape[1])))
    return _ad_from(J.T @ fv, J.T @ gf + dtau_dq @ gq)


def zoh_matrices(cfg: SeaConfig):
    """Discrete (Ad, Bd) of x = [l_M, ldot_M] with held inputs u = [F, l]:
    xdot = [[0, 1], [-k_S/M, -b_M/M]] x + [[0, 0], [1/M, k_S/M]] u.

    ``cfg.discretisation`` "zoh": exact zero-order hold (expm);
    "symplectic_euler": v+ = v + dt a(x, u), l_M+ = l_M + dt v+.
    """
    import scipy.linalg

    m, k, b = cfg.mass, cfg.spring_stiffness, cfg.damping
    if cfg.discretisation == "symplectic_euler":
        dt = cfg.time_step
        Ad = np.array([[1 - dt ** 2 * k / m, dt * (1 - dt * b / m)],
                       [-dt * k / m, 1 - dt * b / m]])
        Bd = np.array([[dt ** 2 / m, dt ** 2 * k / m],
                       [dt / m, dt * k / m]])
        return Ad, Bd
    A = np.array([[0.0, 1.0], [-k / m, -b / m]])
    B = np.array([[0.0, 0.0], [1.0 / m, k / m]])
    aug = np.zeros((4, 4))
    aug[:2, :2], aug[:2, 2:] = A, B
    e = scipy.linalg.expm(aug * cfg.time_step)
    return e[:2, :2], e[:2, 2:]


# --------------------------------------------------------------------------
# SeaBank

@TemplateSystem.define("SeaBank_", T_list=_SCALARS)
def SeaBank_(T):

    class Impl(LeafSystem_[T]):
        """N linear SEAs (plant).  Discrete at ``config.rate_hz``.

        .. pydrake_system::

            name: SeaBank
            input_ports:
            - motor_current
            - joint_state
            output_ports:
            - joint_torque
            - actuator_force
            - load_cell_force
            - motor_angle
            - actuator_length
            - motor_position

        * ``motor_current`` (N, A): commanded current (saturated here at
          +-current_limit when ``saturation_enabled``).
        * ``joint_state`` (2N): q then v of the driven joints.
        * ``joint_torque`` (N, N m): tau = J(q)^T f, direct feedthrough of
          the current ``joint_state`` (no extra sample of lag).
        * ``actuator_force`` (N, N): true spring force k_S (l_M - l(q)).
        * ``load_cell_force`` (N, N): measured (noise + 12-bit ADC).
        * ``motor_angle`` (N, rad): encoder theta = 2 pi b (l_M - C)/gamma,
          quantized to 2 pi / 8192.
        * ``actuator_length``, ``motor_position`` (N, m): true l(q), l_M
          (cheat ports for tests).

        Discrete state: [l_M (N); l_M dot (N)] plus, with noise on, one
        sample counter for the counter-based RNG.
        """

        def _construct(self, config=None, geometry=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            config = SeaConfig() if config is None else config
            config.validate()
            n = config.num_actuators
            if geometry is None:
                geometry = LinearGeometry(np.zeros(n))
            gn = getattr(geometry, "num_actuators", n)
            if gn != n:
                raise ThorInputError(
                    f"geometry has {gn} actuators, SeaConfig.num_actuators "
                    f"is {n}")
            self._config = config
            self._geometry = geometry
            self._n = n
            self._Ad, self._Bd = zoh_matrices(config)
            self._philox = np.random.Philox(key=config.seed)
            self._philox_key = self._philox.state["state"]["key"].copy()
            self._rng = np.random.Generator(self._philox)
            # Default state: spring unloaded at q = 0, motor at rest.
            x0 = self.initial_state(np.zeros(n), 0.0)
            self._xd_index = self.DeclareDiscreteState(
                BasicVector_[T](np.asarray(x0, dtype=float).tolist()))
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=config.time_step, offset_sec=0.0,
                update=self._update)
            self._i_port = self.DeclareVectorInputPort("motor_current", n)
            self._q_port = self.DeclareVectorInputPort("joint_state", 2 * n)
            deps = {self.xd_ticket(),
                    self.input_port_ticket(self._q_port.get_index())}
            self._ports = {}
            for name, calc in (
                    ("joint_torque", self._calc_torque),
                    ("actuator_force", self._calc_force),
                    ("load_cell_force", self._calc_load_cell),
                    ("motor_angle", self._calc_motor_angle),
                    ("actuator_length", self._calc_length),
                    ("motor_position", self._calc_motor_position)):
                self._ports[name] = self.DeclareVectorOutputPort(
                    name, BasicVector_[T](n), calc,
                    prerequisites_of_calc=deps)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._config, other._geometry,
                            converter=converter)

        # -- helpers -------------------------------------------------------
        @property
        def config(self) -> SeaConfig:
            return self._config

        @property
        def geometry(self):
            return self._geometry

        def _x(self, context):
            return context.get_discrete_state(self._xd_index).CopyToVector()

        def _q(self, context):
            return self._q_port.Eval(context)[:self._n]

        def _lengths(self, context):
            # l(q): evaluated once per tick through the (cached) output port.
            return np.asarray(self._ports["actuator_length"].Eval(context))

        def _spring_force(self, context):
            return np.asarray(self._ports["actuator_force"].Eval(context))

        # -- outputs -------------------------------------------------------
        def _calc_torque(self, context, out):
            f = self._spring_force(context)
            tau = _geometry_torques(self._geometry,
                                    np.asarray(self._q(context)), f)
            out.SetFromVector(tau)

        def _calc_force(self, context, out):
            x = self._x(context)
            out.SetFromVector(self._config.spring_stiffness * (
                x[:self._n] - self._lengths(context)))

        def _calc_load_cell(self, context, out):
            cfg = self._config
            f = self._spring_force(context)
            if cfg.noise_enabled:
                k = int(round(float(_values(self._x(context))[-1])))
                f = f + cfg.load_cell_noise_rms * self._noise(k)
            if cfg.quantization_enabled:
                lsb = cfg.load_cell_lsb
                fv = np.clip(_values(f), -cfg.load_cell_full_scale,
                             cfg.load_cell_full_scale - lsb)
                f = np.round(fv / lsb) * lsb
            out.SetFromVector(f)

        def _noise(self, k):
            """N standard normal draws of sample k: those of
            ``Generator(Philox(key=seed, counter=k))``, from one bit
            generator whose counter is reset (a new generator per sample
            costs 4x more)."""
            bitgen = self._philox
            bitgen.state = {
                "bit_generator": "Philox",
                "state": {"counter": np.array([k, 0, 0, 0], np.uint64),
                          "key": self._philox_key},
                "buffer": np.zeros(4, np.uint64), "buffer_pos": 4,
                "has_uint32": 0, "uinteger": 0}
            return self._rng.standard_normal(self._n)

        def _calc_motor_angle(self, context, out):
            cfg = self._config
            x = self._x(context)
            theta = (2 * math.pi * cfg.pulley_ratio / cfg.ball_screw_pitch
                     * (x[:self._n] - cfg.encoder_offset))
            if cfg.quantization_enabled:
                step = 2 * math.pi / cfg.encoder_counts_per_rev
                theta = np.floor(_values(theta) / step) * step
            out.SetFromVector(theta)

        def _calc_length(self, context, out):
            out.SetFromVector(_geometry_lengths(self._geometry, np.asarray(
                self._q(context))))

        def _calc_motor_position(self, context, out):
            out.SetFromVector(self._x(context)[:self._n])

        # -- dynamics ------------------------------------------------------
        def _update(self, context, discrete_state):
            """One step of M lddot_M = F - k_S (l_M - l) - b_M ldot_M with
            the motor force F = k_f i (+ friction) and the joint-side length
            l(q) held over the step (``SeaConfig.discretisation``), then the
            speed saturation |ldot_M| <= max_speed."""
            cfg = self._config
            n = self._n
            x = self._x(context)
            lm, vm = x[:n], x[n:2 * n]
            i = np.asarray(self._i_port.Eval(context))
            if cfg.saturation_enabled:
                i = _clip(i, cfg.current_limit)
            length = self._lengths(context)
            f_motor = cfg.k_f * i
            Ad, Bd = self._Ad, self._Bd
            lm_free = Ad[0, 0] * lm + Ad[0, 1] * vm + Bd[0, 0] * f_motor + (
                Bd[0, 1] * length)
            vm_free = Ad[1, 0] * lm + Ad[1, 1] * vm + Bd[1, 0] * f_motor + (
                Bd[1, 1] * length)
            if cfg.friction_enabled:
                f_net = f_motor - cfg.spring_stiffness * (lm - length) - (
                    cfg.damping * vm)
                lm_new, vm_new = self._apply_friction(
                    lm, vm, f_net, lm_free, vm_free)
            else:
                lm_new, vm_new = lm_free, vm_free
            if cfg.speed_limit_enabled:
                # Speed saturation; the position follows the clamped speed
                # (exact for symplectic Euler, l_M+ = l_M + dt v+).
                vm_lim = _clip(vm_new, cfg.max_speed)
                lm_new = lm_new + cfg.time_step * (vm_lim - vm_new)
                vm_new = vm_lim
            x_next = np.array(x, copy=True)
            x_next[:n] = lm_new
            x_next[n:2 * n] = vm_new
            if cfg.noise_enabled:
                x_next[-1] = x[-1] + 1.0
            discrete_state.get_mutable_vector(self._xd_index).SetFromVector(
                x_next)

        def _apply_friction(self, lm, vm, f_net, lm_free, vm_free):
            """Stick/slip with a smooth (Stribeck) band, no chatter.

            * At rest (v = 0 exactly) with |net force| <= F_s (breakaway):
              stays stuck, l_M and v unchanged.
            * Otherwise kinetic friction F_k(|v|) = F_c + (F_s - F_c)
              exp(-(v/v_s)^2) opposes the motion over the step (held like
              the motor force); if it would reverse the velocity within the
              step the mass is captured (v = 0).
            """
            cfg = self._config
            v0 = _values(vm)
            fk = cfg.coulomb_friction + (
                cfg.static_friction - cfg.coulomb_friction) * np.exp(
                    -(np.abs(v0) / cfg.stribeck_velocity) ** 2)
            fnv = _values(f_net)
            at_rest = v0 == 0.0
            stuck = at_rest & (np.abs(fnv) <= cfg.static_friction)
            direction = np.where(at_rest, np.sign(fnv), np.sign(
                _values(vm_free)))
            f_fr = -direction * fk
            lm_s = lm_free + self._Bd[0, 0] * f_fr
            vm_s = vm_free + self._Bd[1, 0] * f_fr
            captured = np.sign(_values(vm_s)) != direction
            vm_s = np.where(captured, 0.0 * v0, vm_s)
            lm_new = np.where(stuck, lm, lm_s)
            vm_new = np.where(stuck, 0.0 * v0, vm_s)
            return lm_new, vm_new

        # -- initial conditions -------------------------------------------
        def initial_state(self, q, force=0.0) -> np.ndarray:
            """Discrete state with the spring at ``force`` [N] at joint q.

            l_M = l(q) + f / k_S, motor at rest, RNG counter 0.
            """
            q = np.asarray(q, dtype=float).reshape(-1)[:self._n]
            f = np.broadcast_to(np.asarray(force, float), (self._n,))
            lm = np.asarray(self._geometry.lengths(q), float) + (
                f / self._config.spring_stiffness)
            x = np.concatenate([lm, np.zeros(self._n)])
            if self._config.noise_enabled:
                x = np.concatenate([x, [0.0]])
            return x

        def set_initial_state(self, context, q, force=0.0) -> None:
            """Writes :meth:`initial_state` into ``context`` (float only)."""
            context.SetDiscreteState(self._xd_index,
                                     self.initial_state(q, force))

    return Impl


SeaBank = SeaBank_[None]


# --------------------------------------------------------------------------
# Discretised filters (coefficients; shared with the analytic checks).

def tustin(num, den, fs, prewarp_hz=None):
    """Bilinear transform of a continuous TF; (b, a) normalized a[0] = 1.

    With ``prewarp_hz`` the map matches the continuous response exactly at
    that frequency (used for the notch so it sits at 249/340 Hz).
    """
    if prewarp_hz is not None:
        w0 = 2 * math.pi * prewarp_hz
        fs_eff = w0 / (2 * math.tan(w0 / (2 * fs)))
    else:
        fs_eff = fs
    b, a = scipy.signal.bilinear(num, den, fs=fs_eff)
    b = np.asarray(b, float) / a[0]
    a = np.asarray(a, float) / a[0]
    if b.size < a.size:
        b = np.concatenate([np.zeros(a.size - b.size), b])
    return b, a


def controller_filters(cfg: SeaForceControllerConfig) -> dict:
    """Discrete filter coefficients of the force controller.

    Returns dict of (b, a) pairs: ``deriv`` (s wc/(s+wc), Tustin), ``notch``
    (list per actuator, eq. 2.18, Tustin prewarped at the notch),
    ``inv_plant`` (Q_d/P_n, Tustin), ``qd`` (eq. 2.19, Tustin).
    """
    fs = cfg.rate_hz
    wc = 2 * math.pi * cfg.derivative_cutoff_hz
    out = {"deriv": tustin([wc, 0.0], [1.0, wc], fs)}
    notches = []
    for fn in cfg.notch_frequencies():
        if cfg.notch_enabled:
            wn = 2 * math.pi * fn
            notches.append(tustin([1.0, 0.0, wn ** 2],
                                  [1.0, wn / cfg.notch_q, wn ** 2], fs,
                                  prewarp_hz=fn))
        else:
            notches.append((np.array([1.0, 0.0, 0.0]),
                            np.array([1.0, 0.0, 0.0])))
    out["notch"] = notches
    wd = 2 * math.pi * cfg.dob_cutoff_hz
    wp = 2 * math.pi * cfg.nominal_omega_n_hz
    qd_den = [1.0, math.sqrt(2) * wd, wd ** 2]
    out["qd"] = tustin([wd ** 2], qd_den, fs)
    # Q_d / P_n with P_n = k_f wp^2 / (s^2 + 2 zeta wp s + wp^2)  (eq. 2.16)
    num = np.array([1.0, 2 * cfg.nominal_zeta * wp, wp ** 2]) * (
        wd ** 2 / (cfg.nominal_k_f * wp ** 2))
    out["inv_plant"] = tustin(num, qd_den, fs)
    return out


@dataclass
class _Layout:
    n: int
    names: tuple = ("integ", "deriv", "notch1", "notch2", "inv1", "inv2",
                    "qd1", "qd2", "i_prev")

    def sl(self, name):
        k = self.names.index(name)
        return slice(k * self.n, (k + 1) * self.n)

    @property
    def size(self):
        return len(self.names) * self.n


# --------------------------------------------------------------------------
# SeaForceController

@TemplateSystem.define("SeaForceController_", T_list=_SCALARS)
def SeaForceController_(T):

    class Impl(LeafSystem_[T]):
        """Force loop of Fig. 2.7, vectorized over N SISO actuators.

        .. pydrake_system::

            name: SeaForceController
            input_ports:
            - force_desired
            - force_measured
            - gains (optional)
            output_ports:
            - motor_current
            - current_demanded
            - disturbance_estimate

        * ``force_desired``, ``force_measured`` (N, N).
        * ``gains`` (3N): [Kp (N) A/N; Ki (N) A/(N s); Kd (N) A s/N].  If
          unconnected, the config gains are used.  Changing it changes only
          the PID output, never the DOB (whose P_n is the open-loop plant).
        * ``motor_current`` (N, A): the limited demand, a direct function of
          the current inputs and state (no computation delay).
        * ``current_demanded`` (N, A): pre-saturation demand (fed to DOB).
        * ``disturbance_estimate`` (N, A): d_hat of the DOB.

        Per actuator, tick k with e = f_d - f_m:
            d = D_z(e);  pid = Kp e + I + Kd d;  u = N_z(f_d/k_f + pid)
            d_hat = (Q_d/P_n)_z f_m - Q_d,z i_dem[k-1]
            i_dem = u - d_hat  (or u if DOB off, or the guard trips:
                                |u - d_hat| > 0.95 i_max)
            i = clip(i_dem, +-i_max);  I += Ki e dt  unless saturated in
                                       the direction of e (anti-windup).
        """

        def _construct(self, config=None, converter=None):
            LeafSystem_[T].__init__(self, converter)
            config = SeaForceControllerConfig() if config is None else config
            config.validate()
            self._config = config
            n = config.num_actuators
            self._n = n
            self._layout = _Layout(n)
            self._sl = {name: self._layout.sl(name)
                        for name in self._layout.names}
            g = self.default_gains()
            self._default_kpid = g[:n], g[n:2 * n], g[2 * n:]
            filt = controller_filters(config)
            self._deriv = filt["deriv"]
            nb = np.array([b for b, _ in filt["notch"]])   # (n, 3)
            na = np.array([a for _, a in filt["notch"]])
            self._notch_b, self._notch_a = nb.T.copy(), na.T.copy()
            self._inv = filt["inv_plant"]
            self._qd = filt["qd"]
            self._xd_index = self.DeclareDiscreteState(self._layout.size)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=config.time_step, offset_sec=0.0,
                update=self._update)
            self._fd_port = self.DeclareVectorInputPort("force_desired", n)
            self._fm_port = self.DeclareVectorInputPort("force_measured", n)
            self._gains_port = self.DeclareVectorInputPort("gains", 3 * n)
            # One evaluation of the loop per tick, shared by the outputs and
            # the update (a cache entry: recomputed only when the state or
            # an input changes).
            self._step_cache = self.DeclareCacheEntry(
                description="force loop step",
                value_producer=ValueProducer(
                    allocate=lambda: AbstractValue.Make(object()),
                    calc=lambda c, v: v.set_value(self._step(c))),
                prerequisites_of_calc={self.all_sources_ticket()})
            self.DeclareVectorOutputPort(
                "motor_current", BasicVector_[T](n),
                lambda c, o: o.SetFromVector(self._step_cache.Eval(c)[0]))
            self.DeclareVectorOutputPort(
                "current_demanded", BasicVector_[T](n),
                lambda c, o: o.SetFromVector(self._step_cache.Eval(c)[1]))
            self.DeclareVectorOutputPort(
                "disturbance_estimate", BasicVector_[T](n),
                lambda c, o: o.SetFromVector(self._step_cache.Eval(c)[2]))

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._config, converter=converter)

        @property
        def config(self) -> SeaForceControllerConfig:
            return self._config

        def default_gains(self) -> np.ndarray:
            c = self._config
            return np.concatenate([np.full(self._n, c.kp),
                                   np.full(self._n, c.ki),
                                   np.full(self._n, c.kd)])

        def _gains(self, context):
            n = self._n
            if self._gains_port.HasValue(context):
                g = self._gains_port.Eval(context)
                return g[:n], g[n:2 * n], g[2 * n:]
            return self._default_kpid

        def _step(self, context):
            """(i_out, i_dem, d_hat, x_next) at this tick."""
            cfg = self._config
            sl = self._sl
            x = context.get_discrete_state(self._xd_index).CopyToVector()
            fd = np.asarray(self._fd_port.Eval(context))
            fm = np.asarray(self._fm_port.Eval(context))
            kp, ki, kd = self._gains(context)
            e = fd - fm
            # derivative filter (TDF-II, first order)
            (b0, b1), (_, a1) = self._deriv
            s_d = x[sl["deriv"]]
            d = b0 * e + s_d
            s_d_next = b1 * e - a1 * d
            integ = x[sl["integ"]]
            pid = kp * e + integ + kd * d
            ff = fd / cfg.nominal_k_f if cfg.feedforward_enabled else 0 * fd
            xn = ff + pid
            nb, na = self._notch_b, self._notch_a
            s1, s2 = x[sl["notch1"]], x[sl["notch2"]]
            u = nb[0] * xn + s1
            n1_next = nb[1] * xn - na[1] * u + s2
            n2_next = nb[2] * xn - na[2] * u
            # DOB: inverse nominal plant on f_m, Q_d on last demand
            (ib0, ib1, ib2), (_, ia1, ia2) = self._inv
            (qb0, qb1, qb2), (_, qa1, qa2) = self._qd
            i_prev = x[sl["i_prev"]]
            r1, r2 = x[sl["inv1"]], x[sl["inv2"]]
            y_inv = ib0 * fm + r1
            inv1_next = ib1 * fm - ia1 * y_inv + r2
            inv2_next = ib2 * fm - ia2 * y_inv
            t1, t2 = x[sl["qd1"]], x[sl["qd2"]]
            y_q = qb0 * i_prev + t1
            qd1_next = qb1 * i_prev - qa1 * y_q + t2
            qd2_next = qb2 * i_prev - qa2 * y_q
            d_hat = y_inv - y_q
            imax = cfg.current_limit
            if cfg.dob_enabled:
                cand = u - d_hat
                if cfg.dob_guard_enabled:
                    trip = np.abs(_values(cand)) > (
                        cfg.dob_guard_fraction * imax)
                    i_dem = np.where(trip, u, cand)
                else:
                    i_dem = cand
            else:
                i_dem = u
            i_out = _clip(i_dem, imax)
            integ_next = integ + ki * e * cfg.time_step
            if cfg.anti_windup:
                iv, ev = _values(i_dem), _values(e)
                hold = (np.abs(iv) >= imax) & (np.sign(ev) == np.sign(iv))
                integ_next = np.where(hold, integ, integ_next)
            # In _Layout.names order.
            x_next = np.concatenate([
                integ_next, s_d_next, n1_next, n2_next, inv1_next, inv2_next,
                qd1_next, qd2_next, i_dem]).astype(x.dtype, copy=False)
            return i_out, i_dem, d_hat, x_next

        def _update(self, context, discrete_state):
            x_next = self._step_cache.Eval(context)[3]
            discrete_state.get_mutable_vector(self._xd_index).SetFromVector(
                x_next)

        def initial_state(self, force=0.0, force_measured=None):
            """Steady-state filter state for a constant force (N).

            Sets the DOB filters as if f_m and the demand had been constant
            (so d_hat starts at its steady value) and the notch at rest.
            """
            cfg = self._config
            L = self._layout
            n = self._n
            f = np.broadcast_to(np.asarray(force, float), (n,))
            fm = f if force_measured is None else np.broadcast_to(
                np.asarray(force_measured, float), (n,))
            x = np.zeros(L.size)
            ff = f / cfg.nominal_k_f if cfg.feedforward_enabled else 0 * f

            def ss(b, a, u):  # TDF-II steady state for constant input u
                y = u * np.sum(b, axis=0) / np.sum(a, axis=0)
                s2 = b[2] * u - a[2] * y
                s1 = b[1] * u - a[1] * y + s2
                return s1, s2

            nb, na = self._notch_b, self._notch_a
            x[L.sl("notch1")], x[L.sl("notch2")] = ss(nb, na, ff)
            x[L.sl("inv1")], x[L.sl("inv2")] = ss(*self._inv, fm)
            i0 = fm / cfg.nominal_k_f
            x[L.sl("qd1")], x[L.sl("qd2")] = ss(*self._qd, i0)
            x[L.sl("i_prev")] = i0
            return x

        def set_initial_state(self, context, force=0.0):
            context.SetDiscreteState(self._xd_index,
                                     self.initial_state(force))

    return Impl


SeaForceController = SeaForceController_[None]
