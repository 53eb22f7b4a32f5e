"""Test diagrams of the SEA force loop (Sec. 2.4, 2.5.1) and analytic models.

* ``make_open_loop``: SeaBank with its ends locked, current in, force out
  (the sysid fixture of Sec. 2.4.1).
* ``make_force_loop``: SeaBank + SeaForceController, ends locked or driving a
  rigid load inertia through a lever (``LoadInertia``).
* ``make_pendulum_swing``: SeaBank driving a rigid pendulum through a lever
  (energy test).
* ``make_locked_pair``: two SEAs on a 2-DOF parallel mechanism held at a
  fixed q (Fig. 2.11: joint torques in, joint torques measured out).
* ``analytic_open_loop`` / ``analytic_closed_loop``: the closed forms of
  eqs. 2.16-2.19, continuous or with the controller's discretisation,
  computed independently of the LeafSystems for cross-checks.

All systems share one discrete period, so every diagram here linearizes
(see thor_drake.analysis.frequency.linearize) and simulates with Drake's
Simulator.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem_
from pydrake.systems.primitives import (ConstantVectorSource, MatrixGain,
                                        VectorLogSink)
from pydrake.systems.scalar_conversion import TemplateSystem

from thor_drake.actuation.sea import (LinearGeometry, SeaBank, SeaConfig,
                                      SeaForceController,
                                      SeaForceControllerConfig,
                                      controller_filters)
from thor_drake.errors import ThorInputError

GRAVITY = 9.81


class LockedEnds(LinearGeometry):
    """Actuator ends clamped: l(q) = l0 for any q (J = 0)."""

    def __init__(self, num_actuators=1, length=0.0):
        super().__init__(np.zeros(num_actuators),
                         np.full(num_actuators, float(length)))


@TemplateSystem.define("LoadInertia_", T_list=(float, AutoDiffXd))
def LoadInertia_(T):

    class Impl(LeafSystem_[T]):
        """N independent rigid rotors (optionally pendulums), discrete.

        I qdd = tau - m g r_c sin(q) - c qd, symplectic Euler at ``rate_hz``
        (velocity first, then position with the new velocity), so coupled
        to a SeaBank at the same rate the pair is symplectic Euler on the
        joint system and energy does not drift.

        Input ``joint_torque`` (N); output ``joint_state`` (2N, q then v).
        """

        def _construct(self, inertia=1.0, rate_hz=2000.0, num=1,
                       gravity_moment=0.0, damping=0.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if not (inertia > 0 and rate_hz > 0):
                raise ThorInputError("LoadInertia needs inertia > 0 and "
                                     "rate_hz > 0")
            self._args = (inertia, rate_hz, num, gravity_moment, damping)
            self._n = num
            self._dt = 1.0 / rate_hz
            self._xd = self.DeclareDiscreteState(2 * num)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self._dt, offset_sec=0.0, update=self._update)
            self._tau = self.DeclareVectorInputPort("joint_torque", num)
            self.DeclareStateOutputPort("joint_state", self._xd)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._args, converter=converter)

        def _update(self, context, ds):
            inertia, _, n, mgr, c = self._args
            x = context.get_discrete_state(self._xd).CopyToVector()
            tau = self._tau.Eval(context)
            q, v = x[:n], x[n:]
            acc = (tau - mgr * np.array([np.sin(qi) for qi in q])
                   - c * v) / inertia
            v_new = v + self._dt * acc
            x_new = np.concatenate([q + self._dt * v_new, v_new])
            ds.get_mutable_vector(self._xd).SetFromVector(x_new)

        def energy(self, x):
            inertia, _, n, mgr, _ = self._args
            q, v = x[:n], x[n:]
            return 0.5 * inertia * v @ v + mgr * np.sum(1 - np.cos(q))

    return Impl


LoadInertia = LoadInertia_[None]


def _add_loggers(builder, ports, period):
    logs = {}
    for name, port in ports.items():
        logs[name] = builder.AddSystem(VectorLogSink(port.size(), period))
        logs[name].set_name(f"log_{name}")
        builder.Connect(port, logs[name].get_input_port())
    return logs


def make_open_loop(bank_config=None, log_period=None):
    """Locked-ends SeaBank.  Input ``motor_current``; outputs
    ``actuator_force``, ``load_cell_force``.  Returns (diagram, parts)."""
    cfg = bank_config or SeaConfig(num_actuators=1)
    b = DiagramBuilder()
    bank = b.AddSystem(SeaBank(config=cfg, geometry=LockedEnds(
        cfg.num_actuators)))
    bank.set_name("sea_bank")
    q = b.AddSystem(ConstantVectorSource(np.zeros(2 * cfg.num_actuators)))
    b.Connect(q.get_output_port(), bank.GetInputPort("joint_state"))
    b.ExportInput(bank.GetInputPort("motor_current"), "motor_current")
    for name in ("actuator_force", "load_cell_force"):
        b.ExportOutput(bank.GetOutputPort(name), name)
    logs = {}
    if log_period:
        logs = _add_loggers(b, {n: bank.GetOutputPort(n) for n in (
            "actuator_force", "load_cell_force")}, log_period)
    d = b.Build()
    return d, {"bank": bank, "logs": logs}


def make_force_loop(bank_config=None, controller_config=None,
                    load_inertia=None, lever_arm=0.05, log_period=None,
                    force_measured="load_cell_force"):
    """SeaBank + SeaForceController.

    Args:
        load_inertia: None for locked ends, else a rigid load [kg m^2]
            driven through ``lever_arm`` [m] (l = r q).
        force_measured: bank output fed back ("load_cell_force" or, for an
            ideal sensor, "actuator_force").

    Exported: input ``force_desired`` (and ``gains``, unconnected = config
    defaults); outputs ``actuator_force``, ``load_cell_force``,
    ``motor_current``, ``current_demanded``, ``disturbance_estimate``.
    """
    bcfg = bank_config or SeaConfig(num_actuators=1)
    ccfg = controller_config or SeaForceControllerConfig(
        num_actuators=bcfg.num_actuators)
    if ccfg.num_actuators != bcfg.num_actuators:
        raise ThorInputError("bank and controller num_actuators differ")
    if ccfg.rate_hz != bcfg.rate_hz:
        raise ThorInputError("bank and controller rate_hz differ")
    n = bcfg.num_actuators
    b = DiagramBuilder()
    if load_inertia is None:
        geom = LockedEnds(n)
    else:
        geom = LinearGeometry(np.full(n, lever_arm))
    bank = b.AddSystem(SeaBank(config=bcfg, geometry=geom))
    bank.set_name("sea_bank")
    ctl = b.AddSystem(SeaForceController(config=ccfg))
    ctl.set_name("sea_force_controller")
    load = None
    if load_inertia is None:
        q = b.AddSystem(ConstantVectorSource(np.zeros(2 * n)))
        b.Connect(q.get_output_port(), bank.GetInputPort("joint_state"))
    else:
        load = b.AddSystem(LoadInertia(load_inertia, bcfg.rate_hz, n))
        load.set_name("load")
        b.Connect(load.get_output_port(), bank.GetInputPort("joint_state"))
        b.Connect(bank.GetOutputPort("joint_torque"),
                  load.get_input_port())
    b.Connect(bank.GetOutputPort(force_measured),
              ctl.GetInputPort("force_measured"))
    b.Connect(ctl.GetOutputPort("motor_current"),
              bank.GetInputPort("motor_current"))
    b.ExportInput(ctl.GetInputPort("force_desired"), "force_desired")
    b.ExportInput(ctl.GetInputPort("gains"), "gains")
    for name in ("actuator_force", "load_cell_force"):
        b.ExportOutput(bank.GetOutputPort(name), name)
    for name in ("motor_current", "current_demanded",
                 "disturbance_estimate"):
        b.ExportOutput(ctl.GetOutputPort(name), name)
    logs = {}
    if log_period:
        ports = {n_: bank.GetOutputPort(n_) for n_ in (
            "actuator_force", "load_cell_force")}
        ports.update({n_: ctl.GetOutputPort(n_) for n_ in (
            "motor_current", "disturbance_estimate", "current_demanded")})
        logs = _add_loggers(b, ports, log_period)
    d = b.Build()
    d.set_name("sea_force_loop")
    return d, {"bank": bank, "controller": ctl, "load": load, "logs": logs}


def make_pendulum_swing(bank_config=None, inertia=0.4, mass=5.0,
                        com_distance=0.3, lever_arm=0.05, log_period=None):
    """One SEA driving a rigid pendulum through a constant lever arm.

    Motor current is an exported input ``motor_current``.  Returns
    (diagram, parts) with ``parts["energy"](context)`` the total energy
    (motor mass KE + spring PE + pendulum KE + gravity PE).
    """
    cfg = bank_config or SeaConfig(num_actuators=1)
    b = DiagramBuilder()
    geom = LinearGeometry(np.array([lever_arm]))
    bank = b.AddSystem(SeaBank(config=cfg, geometry=geom))
    load = b.AddSystem(LoadInertia(inertia, cfg.rate_hz, 1,
                                   mass * GRAVITY * com_distance, 0.0))
    b.Connect(load.get_output_port(), bank.GetInputPort("joint_state"))
    b.Connect(bank.GetOutputPort("joint_torque"), load.get_input_port())
    b.ExportInput(bank.GetInputPort("motor_current"), "motor_current")
    d = b.Build()

    def energy(context):
        xb = bank.GetMyContextFromRoot(context).get_discrete_state(
            0).CopyToVector()
        xl = load.GetMyContextFromRoot(context).get_discrete_state(
            0).CopyToVector()
        lm, vm = xb[0], xb[1]
        f = cfg.spring_stiffness * (lm - lever_arm * xl[0])
        return (0.5 * cfg.mass * vm ** 2 + 0.5 * f ** 2 / cfg.spring_stiffness
                + load.energy(xl))

    return d, {"bank": bank, "load": load, "energy": energy}


class _PairGeometryAtFixedQ:
    """A 2-DOF mechanism frozen at q0: lengths/jacobian evaluated at q0."""

    def __init__(self, mechanism, q0):
        self.mechanism = mechanism
        self.q0 = np.asarray(q0, float)
        self.num_actuators = 2
        self.J = np.asarray(mechanism.jacobian(self.q0), float)
        self.l0 = np.asarray(mechanism.lengths(self.q0), float)

    def lengths(self, q):
        return self.l0

    def jacobian(self, q):
        return self.J


def make_locked_pair(mechanism, q0=(0.0, 0.0), bank_config=None,
                     controller_config=None, log_period=None):
    """Fig. 2.11 fixture: a 2-DOF pair locked at ``q0`` (shin and foot in a
    test fixture).  Input ``torque_desired`` (2, N m, joint order of the
    mechanism); f_d = J^-T tau_d (eq. 2.21); output ``torque_measured`` =
    J^T f_load_cell (eq. 2.3) and ``torque_true`` = J^T f.
    """
    bcfg = bank_config or SeaConfig(num_actuators=2)
    ccfg = controller_config or SeaForceControllerConfig(
        num_actuators=2, notch_hz=340.0)
    geom = _PairGeometryAtFixedQ(mechanism, q0)
    J = geom.J
    b = DiagramBuilder()
    bank = b.AddSystem(SeaBank(config=bcfg, geometry=geom))
    ctl = b.AddSystem(SeaForceController(config=ccfg))
    qsrc = b.AddSystem(ConstantVectorSource(np.concatenate(
        [geom.q0, np.zeros(2)])))
    b.Connect(qsrc.get_output_port(), bank.GetInputPort("joint_state"))
    statics = b.AddSystem(MatrixGain(np.linalg.inv(J.T)))
    statics.set_name("inverse_statics")
    b.Connect(statics.get_output_port(), ctl.GetInputPort("force_desired"))
    b.Connect(bank.GetOutputPort("load_cell_force"),
              ctl.GetInputPort("force_measured"))
    b.Connect(ctl.GetOutputPort("motor_current"),
              bank.GetInputPort("motor_current"))
    meas = b.AddSystem(MatrixGain(J.T))
    b.Connect(bank.GetOutputPort("load_cell_force"), meas.get_input_port())
    b.ExportInput(statics.get_input_port(), "torque_desired")
    b.ExportOutput(meas.get_output_port(), "torque_measured")
    b.ExportOutput(bank.GetOutputPort("joint_torque"), "torque_true")
    logs = {}
    if log_period:
        logs = _add_loggers(b, {"torque_measured": meas.get_output_port(),
                                "torque_true": bank.GetOutputPort(
                                    "joint_torque")}, log_period)
    d = b.Build()

    def setup(diagram, context):
        """Spring unloaded at q0 (the default state assumes q = 0)."""
        bank.set_initial_state(bank.GetMyMutableContextFromRoot(context),
                               geom.q0, 0.0)

    return d, {"bank": bank, "controller": ctl, "logs": logs, "J": J,
               "setup": setup}


# --------------------------------------------------------------------------
# Analytic models (eqs. 2.16-2.19), independent of the LeafSystems.

def analytic_open_loop(f_hz, omega_n_hz=7.08, zeta=0.27, k_f=226.6):
    """F/I (eq. 2.16 times k_f) [N/A]."""
    s = 1j * 2 * math.pi * np.asarray(f_hz, float)
    wn = 2 * math.pi * omega_n_hz
    return k_f * wn ** 2 / (s ** 2 + 2 * zeta * wn * s + wn ** 2)


def _tf_eval(b, a, z):
    """Evaluates sum b_k z^-k / sum a_k z^-k."""
    zi = 1.0 / z
    num = sum(bk * zi ** k for k, bk in enumerate(b))
    den = sum(ak * zi ** k for k, ak in enumerate(a))
    return num / den


def analytic_closed_loop(f_hz, bank_config=None, controller_config=None,
                         discrete=True, actuator=0):
    """f/f_d of Fig. 2.7 with the linear plant (2.16), PID (2.17), notch
    (2.18), DOB (2.19).  Returns (T, L) with L the loop gain P N C.

    discrete=True uses the plant with the bank's discretisation (the
    symplectic-Euler difference equation, or the exact zero-order hold of
    2.16 via scipy) and the controller's Tustin filters and forward-Euler
    integrator, composed as transfer functions at
    z = exp(j w dt):
        i = N (f_d/k_f + C e) - d_hat,  d_hat = (Q_d/P_n) f - Q_d z^-1 i
        T = P N (1/k_f + C) / (1 - Q_d z^-1 + P N C + P Q_d/P_n).
    discrete=False is the same loop in continuous time (no z^-1).
    """
    import scipy.signal

    bcfg = bank_config or SeaConfig(num_actuators=1)
    ccfg = controller_config or SeaForceControllerConfig(num_actuators=1)
    f_hz = np.asarray(f_hz, float)
    kfn = ccfg.nominal_k_f
    dob = 1.0 if ccfg.dob_enabled else 0.0
    ff = 1.0 if ccfg.feedforward_enabled else 0.0
    wn = bcfg.omega_n
    plant_num = [bcfg.k_f * wn ** 2]
    plant_den = [1.0, 2 * bcfg.zeta * wn, wn ** 2]
    if not discrete:
        s = 1j * 2 * math.pi * f_hz
        P = np.polyval(plant_num, s) / np.polyval(plant_den, s)
        wc = 2 * math.pi * ccfg.derivative_cutoff_hz
        C = ccfg.kp + ccfg.ki / s + ccfg.kd * s * wc / (s + wc)
        if ccfg.notch_enabled:
            w = 2 * math.pi * ccfg.notch_frequencies()[actuator]
            N = (s ** 2 + w ** 2) / (s ** 2 + w / ccfg.notch_q * s + w ** 2)
        else:
            N = 1.0
        wd = 2 * math.pi * ccfg.dob_cutoff_hz
        Qd = wd ** 2 / (s ** 2 + math.sqrt(2) * wd * s + wd ** 2)
        wp = 2 * math.pi * ccfg.nominal_omega_n_hz
        Pn = kfn * wp ** 2 / (s ** 2 + 2 * ccfg.nominal_zeta * wp * s
                              + wp ** 2)
        delay = 1.0
    else:
        dt = bcfg.time_step
        z = np.exp(1j * 2 * math.pi * f_hz * dt)
        if bcfg.discretisation == "zoh":
            bz, az, _ = scipy.signal.cont2discrete(
                (plant_num, plant_den), dt, method="zoh")
            P = _tf_eval(np.ravel(bz), np.ravel(az), z)
        else:
            # Symplectic Euler written as the central difference
            # y+ - 2y + y- = dt^2/M (F - k y) - dt b/M (y - y-), f = k y:
            m, k, bm = bcfg.mass, bcfg.spring_stiffness, bcfg.damping
            P = _tf_eval([0.0, k * bcfg.k_f * dt ** 2 / m],
                         [1.0, -2 + dt ** 2 * k / m + dt * bm / m,
                          1 - dt * bm / m], z)
        filt = controller_filters(ccfg)
        D = _tf_eval(*filt["deriv"], z)
        integ = ccfg.ki * dt * z ** -1 / (1 - z ** -1)  # forward Euler
        C = ccfg.kp + integ + ccfg.kd * D
        N = _tf_eval(*filt["notch"][actuator], z)
        Qd = _tf_eval(*filt["qd"], z)
        QdPn = _tf_eval(*filt["inv_plant"], z)
        Pn = Qd / QdPn
        delay = z ** -1
    T = P * N * (ff / kfn + C) / (
        1 + P * N * C + dob * (P * Qd / Pn - Qd * delay))
    return T, P * N * C


def simulate(diagram, context, t_final, inputs=None):
    """Runs Drake's Simulator to ``t_final`` (inputs fixed beforehand)."""
    sim = Simulator(diagram, context)
    sim.Initialize()
    sim.AdvanceTo(t_final)
    return sim


# --------------------------------------------------------------------------
# Experiments (Drake Simulator).

def run_experiment(diagram, input_name, u, rate_hz, outputs, log_rate_hz,
                   setup=None, fixed=None):
    """Feeds the sampled signal ``u`` (rows = time, rate ``rate_hz``, held
    between samples) into ``diagram``'s exported input ``input_name``, logs
    the named exported outputs at ``log_rate_hz`` and runs Drake's
    Simulator over the signal.

    Args:
        setup: optional ``setup(diagram, root_context)`` called before
            simulating (initial states; use GetMyMutableContextFromRoot).
        fixed: dict of other exported inputs to fix, name -> value.

    Returns dict: "t" (log times) and one array (samples x size) per output,
    plus "u" (the input as logged at the same instants).
    """
    from pydrake.trajectories import PiecewisePolynomial
    from pydrake.systems.primitives import TrajectorySource

    u = np.asarray(u, float)
    if u.ndim == 1:
        u = u[:, None]
    n = u.shape[0]
    t = np.arange(n) / rate_hz
    # First-order hold through the samples: exact at every sample instant
    # even with floating-point time; the discrete systems only read it there.
    traj = PiecewisePolynomial.FirstOrderHold(t, u.T)
    b = DiagramBuilder()
    inner = b.AddSystem(diagram)
    src = b.AddSystem(TrajectorySource(traj))
    b.Connect(src.get_output_port(), inner.GetInputPort(input_name))
    period = 1.0 / log_rate_hz
    logs = {"u": b.AddSystem(VectorLogSink(u.shape[1], period))}
    b.Connect(src.get_output_port(), logs["u"].get_input_port())
    for name in outputs:
        port = inner.GetOutputPort(name)
        logs[name] = b.AddSystem(VectorLogSink(port.size(), period))
        b.Connect(port, logs[name].get_input_port())
    outer = b.Build()
    ctx = outer.CreateDefaultContext()
    inner_ctx = inner.GetMyMutableContextFromRoot(ctx)
    for name, value in (fixed or {}).items():
        inner.GetInputPort(name).FixValue(inner_ctx, np.asarray(value, float))
    if setup is not None:
        setup(inner, ctx)
    sim = Simulator(outer, ctx)
    sim.Initialize()
    sim.AdvanceTo(t[-1])
    out = {}
    for name, lg in logs.items():
        log = lg.FindLog(ctx)
        out[name] = log.data().T.copy()
        out["t"] = log.sample_times().copy()
    return out


#: Sec. 2.4.1 sysid defaults.
SYSID_RATE_HZ = 400.0        # response sampled at 400 Hz
OPEN_LOOP_AMPLITUDE = 2.5    # A chirp
CLOSED_LOOP_AMPLITUDE = 100.0  # N chirp


def sysid_open_loop(bank_config=None, duration=40.0, chirp_amplitude=2.5,
                    noise_rms=0.5, f0=0.2, f1=60.0, seed=1, nperseg=1024,
                    fmax=40.0):
    """Open-loop sysid (Sec. 2.4.1): current chirp + 150 Hz band-limited
    noise into the locked-ends bank, load-cell force sampled at 400 Hz,
    H1 estimate, second-order fit.  Returns dict with ``omega_n_hz``,
    ``zeta``, ``dc_gain_n_per_a`` and the FRF arrays (f, H, coherence)."""
    from thor_drake.analysis import sysid

    cfg = bank_config or SeaConfig(num_actuators=1)
    cfg = dataclasses.replace(cfg, num_actuators=1)
    d, _ = make_open_loop(cfg)
    _, u = sysid.excitation(duration, cfg.rate_hz, chirp_amplitude,
                            noise_rms, f0=f0, f1=f1, seed=seed)
    res = run_experiment(d, "motor_current", u, cfg.rate_hz,
                         ["load_cell_force"], SYSID_RATE_HZ)
    uu, yy = res["u"][:, 0], res["load_cell_force"][:, 0]
    f, H, coh = sysid.h1_estimate(uu, yy, SYSID_RATE_HZ, nperseg=nperseg)
    # Known pure delay of the simulated chain: a zero-order-hold plant lags
    # the continuous one by half a sample; the symplectic-Euler plant (the
    # central difference of eq. 2.16) has no such lag.
    delay = 0.5 / cfg.rate_hz if cfg.discretisation == "zoh" else 0.0
    fit = sysid.fit_second_order(f, H, fmax=fmax, coherence=coh,
                                 delay=delay)
    return {"omega_n_hz": fit["omega_n_hz"], "zeta": fit["zeta"],
            "dc_gain_n_per_a": fit["dc_gain"], "fit_rms_rel": fit["rms_rel"],
            "f_hz": f, "H": H, "coherence": coh}


def sysid_closed_loop(bank_config=None, controller_config=None,
                      duration=40.0, chirp_amplitude=100.0, noise_rms=10.0,
                      f0=0.2, f1=100.0, seed=2, nperseg=1024, offset=0.0,
                      fmax=100.0):
    """Closed-loop sysid (Sec. 2.4.2, Fig. 2.8): force chirp + noise into
    the locked-ends force loop, load cell sampled at 400 Hz, H1.  Returns
    dict with ``bandwidth_hz``, ``peak_db``, ``peak_hz`` and the FRF."""
    from thor_drake.analysis import sysid

    bcfg = dataclasses.replace(bank_config or SeaConfig(num_actuators=1),
                               num_actuators=1)
    ccfg = dataclasses.replace(
        controller_config or SeaForceControllerConfig(num_actuators=1),
        num_actuators=1)
    d, _ = make_force_loop(bcfg, ccfg)
    _, u = sysid.excitation(duration, bcfg.rate_hz, chirp_amplitude,
                            noise_rms, f0=f0, f1=f1, seed=seed,
                            offset=offset)
    res = run_experiment(d, "force_desired", u, bcfg.rate_hz,
                         ["load_cell_force", "motor_current"],
                         SYSID_RATE_HZ)
    uu, yy = res["u"][:, 0], res["load_cell_force"][:, 0]
    f, H, coh = sysid.h1_estimate(uu, yy, SYSID_RATE_HZ, nperseg=nperseg)
    figs = sysid.closed_loop_figures(f, H, fmin=0.5, fmax=fmax)
    figs.update({"f_hz": f, "H": H, "coherence": coh,
                 "max_abs_current": float(np.abs(
                     res["motor_current"]).max())})
    return figs
