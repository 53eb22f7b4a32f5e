"""Setpoint conditioning on the high-level computer (Sec. 3.6.1).

Turns the whole-body controller's optimized joint torques tau_a and
accelerations qddot_a into the setpoints sent over the bus:

- torque setpoints tau_a* = H(z) tau_a, a second-order notch at 20 Hz,
  Q = 10 (eq. 3.23), discretised by the bilinear transform with the notch
  frequency prewarped (so the zero sits exactly at 20 Hz);
- velocity setpoints by leaky integration of the accelerations,
  d/dt qdot* = alpha (qdot_hat - qdot*) + qddot_a (eq. 3.24), alpha = 75
  for the lower body and 0 for the upper body, discretised exactly for a
  zero-order-held input over one controller period;
- position setpoints integrate the velocity setpoints and leak toward the
  measured position at the same rate: d/dt q* = alpha (q_hat - q*) + qdot*,
  so that neither drifts.

All of it is plain numpy (:class:`SetpointFilter`) wrapped by the
:class:`SetpointConditioner` LeafSystem.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from thor_drake import conventions as cv
from thor_drake.errors import ThorInputError


@dataclass
class SetpointConfig:
    """Setpoint conditioning (Sec. 3.6.1).

    Attributes:
        notch_hz: torque setpoint notch frequency (20 Hz, eq. 3.23).
        notch_q: notch quality factor (10, eq. 3.23).
        notch_enabled: apply the notch.
        alpha_lower: leak rate of the lower-body velocity/position
            integrators (1/s; 75, Sec. 3.6.1).
        alpha_upper: leak rate for the upper body (1/s; 0, Sec. 3.6.1).
    """
    notch_hz: float = 20.0
    notch_q: float = 10.0
    notch_enabled: bool = True
    alpha_lower: float = 75.0
    alpha_upper: float = 0.0


def notch_sos(notch_hz: float, q: float, period: float) -> np.ndarray:
    """Discrete second-order notch (eq. 3.23) as one SOS section.

    H(s) = (s^2 + w^2) / (s^2 + w/Q s + w^2), bilinear transform with the
    notch frequency prewarped.
    """
    nyquist = 0.5 / period
    if not 0 < notch_hz < nyquist:
        raise ThorInputError(
            f"notch frequency {notch_hz} Hz must be in (0, {nyquist:g}) Hz "
            f"(below Nyquist at {1 / period:g} Hz)")
    if not q > 0:
        raise ThorInputError(f"notch Q must be positive, got {q}")
    w = 2 * np.pi * notch_hz
    b, a = _prewarped_bilinear(w, q, period)
    return np.concatenate([b, a])[None, :]


def _prewarped_bilinear(w, q, period):
    # s -> (2/T)(z-1)/(z+1) with w replaced by its prewarped value, so that
    # the discrete zero is exactly at e^{j w T}.
    wp = 2.0 / period * np.tan(w * period / 2.0)
    c = 2.0 / period
    b = np.array([c * c + wp * wp, 2 * (wp * wp - c * c), c * c + wp * wp])
    a = np.array([c * c + c * wp / q + wp * wp, 2 * (wp * wp - c * c),
                  c * c - c * wp / q + wp * wp])
    return b / a[0], a / a[0]


class SetpointFilter:
    """The conditioning math for n joints at a fixed period (plain numpy).

    State (all arrays of n): notch delay line (2 per joint, direct form II
    transposed), velocity setpoint qdot*, position setpoint q*.
    """

    def __init__(self, *, period: float, alpha: np.ndarray,
                 config: SetpointConfig):
        if not (np.isfinite(period) and period > 0):
            raise ThorInputError(f"period must be positive, got {period}")
        alpha = np.asarray(alpha, dtype=float)
        if np.any(~np.isfinite(alpha)) or np.any(alpha < 0):
            raise ThorInputError(f"alpha must be >= 0, got {alpha}")
        self.period = period
        self.n = alpha.size
        sos = notch_sos(config.notch_hz, config.notch_q, period)[0]
        self.b, self.a = sos[:3], sos[3:]
        self.notch_enabled = config.notch_enabled
        # Exact ZOH discretisation of x' = -alpha x + u (per joint).
        self.decay = np.exp(-alpha * period)
        with np.errstate(divide="ignore", invalid="ignore"):
            self.gain = np.where(alpha > 0, (1 - self.decay) /
                                 np.where(alpha > 0, alpha, 1.0), period)

    def step(self, state: dict, tau, qdd, q_hat, v_hat) -> dict:
        """One period.  Returns the new state dict (inputs are arrays)."""
        if self.notch_enabled:
            z1, z2 = state["z1"], state["z2"]
            tau_f = self.b[0] * tau + z1
            z1n = self.b[1] * tau - self.a[1] * tau_f + z2
            z2n = self.b[2] * tau - self.a[2] * tau_f
        else:
            tau_f, z1n, z2n = tau, state["z1"], state["z2"]
        # (eq. 3.24): qdot* relaxes toward qdot_hat while integrating qdd.
        v_star = v_hat + self.decay * (state["v"] - v_hat) + self.gain * qdd
        q_star = q_hat + self.decay * (state["q"] - q_hat) + \
            self.gain * v_star
        return {"z1": z1n, "z2": z2n, "v": v_star, "q": q_star,
                "tau": tau_f}

    def initial_state(self, tau0, q0, v0) -> dict:
        """Steady state for a constant torque tau0 at q0, v0."""
        tau0 = np.asarray(tau0, float)
        # DF2T steady state with unity DC gain: y = tau0.
        z1 = tau0 - self.b[0] * tau0
        z2 = self.b[2] * tau0 - self.a[2] * tau0
        return {"z1": z1, "z2": z2, "v": np.asarray(v0, float).copy(),
                "q": np.asarray(q0, float).copy(), "tau": tau0.copy()}


def default_alpha(config: SetpointConfig, names=cv.CONTROLLED_JOINTS):
    """alpha per joint: lower body (legs) vs upper body (Sec. 3.6.1)."""
    return np.array([config.alpha_lower if n in cv.LEG_JOINTS else
                     config.alpha_upper for n in names])


class SetpointConditioner(LeafSystem):
    """Wraps :class:`SetpointFilter` for the 30 controlled joints.

    .. pydrake_system::

        name: SetpointConditioner
        input_ports:
        - joint_torque_optimized (30)
        - joint_acceleration_optimized (30)
        - joint_position_estimated (30)
        - joint_velocity_estimated (30)
        output_ports:
        - joint_torque_feedforward (30, tau_a*)
        - joint_velocity_desired (30, qdot_a*)
        - joint_position_desired (30, q_a*)
    """

    def __init__(self, *, period: float, config: SetpointConfig = None,
                 alpha=None, initial_position=None):
        super().__init__()
        config = config or SetpointConfig()
        alpha = default_alpha(config) if alpha is None else alpha
        self.filter = SetpointFilter(period=period, alpha=alpha,
                                     config=config)
        n = self.filter.n
        self._tau = self.DeclareVectorInputPort("joint_torque_optimized", n)
        self._qdd = self.DeclareVectorInputPort(
            "joint_acceleration_optimized", n)
        self._q = self.DeclareVectorInputPort("joint_position_estimated", n)
        self._v = self.DeclareVectorInputPort("joint_velocity_estimated", n)
        self._groups = {k: self.DeclareDiscreteState(n)
                        for k in ("z1", "z2", "v", "tau")}
        q0 = np.zeros(n) if initial_position is None else initial_position
        self._groups["q"] = self.DeclareDiscreteState(
            np.asarray(q0, dtype=float))
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("joint_torque_feedforward",
                                    self._groups["tau"])
        self.DeclareStateOutputPort("joint_velocity_desired",
                                    self._groups["v"])
        self.DeclareStateOutputPort("joint_position_desired",
                                    self._groups["q"])

    def set_initial_state(self, context, *, tau0, q0, v0) -> None:
        """Starts the filters at steady state (no start-up transient)."""
        state = self.filter.initial_state(tau0, q0, v0)
        for k, idx in self._groups.items():
            context.SetDiscreteState(idx, state[k])

    def _update(self, context, ds):
        state = {k: context.get_discrete_state(idx).get_value()
                 for k, idx in self._groups.items()}
        new = self.filter.step(state, self._tau.Eval(context),
                               self._qdd.Eval(context), self._q.Eval(context),
                               self._v.Eval(context))
        for k, idx in self._groups.items():
            ds.set_value(idx, new[k])
