"""SEA actuator layer: each test is a figure or table of the
dissertation (Hopkins 2014, Sec. 2.4, 2.5.1, 3.6.1)."""

import dataclasses
import math

import numpy as np
import pytest
import scipy.signal
from pydrake.systems.analysis import Simulator

from thor_drake import conventions
from thor_drake.actuation import sea as mut
from thor_drake.actuation import sea_diagrams as sd
from thor_drake.analysis import frequency
from thor_drake.errors import ThorInputError

SeaConfig = mut.SeaConfig
CtlConfig = mut.SeaForceControllerConfig

OMEGA_N_HZ = 7.08   # Table 2.3 (empirical)
ZETA = 0.27         # Table 2.3
K_F = 226.6         # N/A, Table 2.3


def _one(**kw):
    return SeaConfig(num_actuators=1, **kw)


def _ctl(**kw):
    return CtlConfig(num_actuators=1, **kw)


# --------------------------------------------------------------------------
# Structure and the plant model

def test_parameters_follow_table_2_3():
    """M_EQ and b_M reproduce Table 2.3's omega_n and zeta with k_S."""
    c = SeaConfig()
    assert c.num_actuators == len(conventions.LEG_JOINTS) == 12
    assert math.sqrt(c.spring_stiffness / c.mass) / (2 * math.pi) == (
        pytest.approx(OMEGA_N_HZ, rel=1e-12))
    assert c.damping / (2 * math.sqrt(c.spring_stiffness * c.mass)) == (
        pytest.approx(ZETA, rel=1e-12))
    assert c.load_cell_lsb == pytest.approx(8900 / 4096)  # 12-bit ADC
    notch = CtlConfig().notch_frequencies()
    for name, fn in zip(conventions.LEG_JOINTS, notch):
        assert fn == (340.0 if "ankle" in name else 249.0)  # Sec. 2.4.2


def test_ports_and_sizes_leg_bank():
    """Port names and sizes of the 12-SEA leg bank are the fixed contract."""
    mech = pytest.importorskip("thor_drake.actuation.mechanisms")
    bank = mut.SeaBank(config=SeaConfig(), geometry=mech.make_leg_actuation())
    n = 12
    assert bank.GetInputPort("motor_current").size() == n
    assert bank.GetInputPort("joint_state").size() == 2 * n
    for name in ("joint_torque", "actuator_force", "load_cell_force",
                 "motor_angle", "actuator_length", "motor_position"):
        assert bank.GetOutputPort(name).size() == n
    ctl = mut.SeaForceController(config=CtlConfig())
    assert ctl.GetInputPort("force_desired").size() == n
    assert ctl.GetInputPort("force_measured").size() == n
    assert ctl.GetInputPort("gains").size() == 3 * n
    assert ctl.GetOutputPort("motor_current").size() == n


def test_joint_torque_is_direct_function_of_joint_state():
    """tau = J(q)^T k_S (l_M - l(q)) evaluated at the *current* joint_state
    input (eq. 2.3), against the mechanism's own torques_from_forces."""
    mech = pytest.importorskip("thor_drake.actuation.mechanisms")
    geom = mech.make_leg_actuation()
    cfg = SeaConfig(noise_enabled=False, quantization_enabled=False)
    bank = mut.SeaBank(config=cfg, geometry=geom)
    ctx = bank.CreateDefaultContext()
    rng = np.random.default_rng(0)
    q0 = rng.uniform(-0.2, 0.2, 12)
    f0 = rng.uniform(-500, 500, 12)
    bank.set_initial_state(ctx, q0, f0)
    bank.GetInputPort("motor_current").FixValue(ctx, np.zeros(12))
    for dq in (0.0, 0.01):
        q = q0 + dq
        bank.GetInputPort("joint_state").FixValue(
            ctx, np.concatenate([q, np.zeros(12)]))
        lm = bank.GetOutputPort("motor_position").Eval(ctx)
        f = cfg.spring_stiffness * (lm - geom.lengths(q))
        np.testing.assert_allclose(
            bank.GetOutputPort("actuator_force").Eval(ctx), f, atol=1e-6)
        np.testing.assert_allclose(
            bank.GetOutputPort("joint_torque").Eval(ctx),
            geom.torques_from_forces(q, f), rtol=1e-10, atol=1e-8)
    # at q0 the spring is at the requested force (initial_state helper)
    bank.GetInputPort("joint_state").FixValue(
        ctx, np.concatenate([q0, np.zeros(12)]))
    np.testing.assert_allclose(
        bank.GetOutputPort("actuator_force").Eval(ctx), f0, atol=1e-6)


def test_autodiff_joint_stiffness_of_leg_bank():
    """Linearizing joint_torque w.r.t. joint_state through Drake's own
    Linearize (bank alone = one discrete group) gives the joint stiffness
    -J^T k_S J plus the dJ/dq f term, checked by central differences."""
    mech = pytest.importorskip("thor_drake.actuation.mechanisms")
    geom = mech.make_leg_actuation()
    cfg = SeaConfig().linearizable()
    bank = mut.SeaBank(config=cfg, geometry=geom)
    ctx = bank.CreateDefaultContext()
    q0 = np.linspace(-0.1, 0.1, 12)
    bank.set_initial_state(ctx, q0, 300.0)
    bank.GetInputPort("motor_current").FixValue(
        ctx, np.full(12, 300.0 / cfg.k_f))  # static balance: i k_f = f
    bank.GetInputPort("joint_state").FixValue(
        ctx, np.concatenate([q0, np.zeros(12)]))
    lin = frequency.linearize(bank, ctx, "joint_state", "joint_torque")
    K = lin.D[:, :12]

    def tau(q):
        lm = geom.lengths(q0) + 300.0 / cfg.spring_stiffness
        return geom.torques_from_forces(
            q, cfg.spring_stiffness * (lm - geom.lengths(q)))

    eps = 1e-7
    K_fd = np.column_stack([(tau(q0 + eps * e) - tau(q0 - eps * e)) / (2 * eps)
                            for e in np.eye(12)])
    np.testing.assert_allclose(K, K_fd, rtol=1e-5, atol=1e-3)
    assert np.allclose(lin.D[:, 12:], 0)       # no velocity dependence
    J = geom.jacobian(q0)
    assert np.linalg.norm(K + cfg.spring_stiffness * J.T @ J) < 0.05 * (
        np.linalg.norm(K))


def test_friction_breakaway_and_sensors():
    """Locked ends, slow current ramp: the motor mass stays put until the
    net force reaches the 200 N breakaway (Sec. 3.6.1); the encoder reads
    theta = 2 pi b l_M / gamma in 8192 counts (eq. 2.12)."""
    cfg = _one(noise_enabled=False)
    d, p = sd.make_open_loop(cfg)
    bank = p["bank"]
    t = np.arange(0, 1.0, 1 / cfg.rate_hz)
    i = 1.5 * t  # A, ramp
    res = sd.run_experiment(d, "motor_current", i, cfg.rate_hz,
                            ["actuator_force"], cfg.rate_hz)
    f = res["actuator_force"][:, 0]
    moved = np.nonzero(np.abs(f) > 1e-9)[0][0]
    i_break = res["u"][moved, 0]
    assert K_F * i_break == pytest.approx(200.0, abs=K_F * 1.5 / 2000 * 2)
    # motor angle: eq. 2.12 quantized to 2 pi / 8192
    ctx = bank.CreateDefaultContext()
    bank.GetInputPort("joint_state").FixValue(ctx, [0.0, 0.0])
    x = bank.initial_state([0.0], 0.0)
    x[0] = 1.234e-3
    ctx.SetDiscreteState(x)
    theta = bank.GetOutputPort("motor_angle").Eval(ctx)[0]
    exact = 2 * math.pi * 3 / 2e-3 * 1.234e-3
    step = 2 * math.pi / 8192
    assert 0 <= exact - theta < step
    assert theta / step == pytest.approx(round(theta / step), abs=1e-9)


def test_load_cell_noise_seeded_and_quantized():
    """2 N RMS noise on a 12-bit ADC, reproducible from the seed."""
    def record(seed):
        cfg = _one(seed=seed, friction_enabled=False)
        d, _ = sd.make_open_loop(cfg)
        res = sd.run_experiment(d, "motor_current", np.full(4000, 1.0),
                                cfg.rate_hz, ["load_cell_force",
                                              "actuator_force"],
                                cfg.rate_hz)
        return res["load_cell_force"][:, 0], res["actuator_force"][:, 0]

    a, true = record(3)
    b, _ = record(3)
    c, _ = record(4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    lsb = 8900 / 4096
    np.testing.assert_allclose(a / lsb, np.round(a / lsb), atol=1e-9)
    err = (a - true)[1000:]
    # 2 N noise + uniform quantization (lsb^2/12) -> sqrt(4 + 0.39) RMS
    assert np.std(err) == pytest.approx(math.sqrt(4 + lsb ** 2 / 12),
                                        rel=0.1)


def test_load_cell_noise_is_the_counter_based_philox_stream():
    """Sample k's draws are those of a fresh Generator(Philox(key=seed,
    counter=k)), whatever was drawn before (the bank reuses one bit
    generator, so the order of evaluation cannot change the noise)."""
    bank = mut.SeaBank(SeaConfig(seed=12345))
    for k in (7, 0, 7, 2 ** 40, 3):
        expected = np.random.Generator(np.random.Philox(
            key=12345, counter=k)).standard_normal(12)
        np.testing.assert_array_equal(bank._noise(k), expected)


# --------------------------------------------------------------------------
# Fig. 2.6 / Table 2.3: open-loop system identification

def test_open_loop_sysid_recovers_table_2_3():
    """Chirp + 150 Hz noise, ends locked, 400 Hz, H1, 2nd-order fit, with
    friction off (noise and quantization on): omega_n, zeta and the D.C.
    gain within 5 % of Table 2.3's empirical column."""
    r = sd.sysid_open_loop(_one(friction_enabled=False), duration=30.0)
    assert r["omega_n_hz"] == pytest.approx(OMEGA_N_HZ, rel=0.05)
    assert r["zeta"] == pytest.approx(ZETA, rel=0.05)
    assert r["dc_gain_n_per_a"] == pytest.approx(K_F, rel=0.05)


def test_open_loop_sysid_with_friction_adds_damping():
    """Friction on: the identified damping rises (physics, not a defect)."""
    r = sd.sysid_open_loop(_one(friction_enabled=True), duration=30.0)
    print("sysid friction on:", {k: v for k, v in r.items()
                                 if not isinstance(v, np.ndarray)})
    assert r["zeta"] > 1.3 * ZETA
    assert r["omega_n_hz"] == pytest.approx(OMEGA_N_HZ, rel=0.1)


# --------------------------------------------------------------------------
# Fig. 2.8: closed-loop force bandwidth

def _force_loop_linear(bcfg, ccfg):
    d, _ = sd.make_force_loop(bcfg, ccfg)
    ctx = d.CreateDefaultContext()
    d.GetInputPort("force_desired").FixValue(ctx, [0.0])
    return frequency.linearize(d, ctx, "force_desired", "actuator_force")


def test_closed_loop_bandwidth_linearize_matches_analytic():
    """Drake-AutoDiff linearization of the force-loop diagram vs the closed
    loop of eqs. 2.16-2.19 with the same gains and discretisation."""
    bcfg, ccfg = _one().linearizable(), _ctl()
    lin = _force_loop_linear(bcfg, ccfg)
    assert lin.time_period == pytest.approx(1 / 2000)
    f = np.linspace(0.25, 250, 4000)
    h = frequency.frequency_response(lin, f)
    T, _ = sd.analytic_closed_loop(f, bcfg, ccfg)
    ours, ref = frequency.summary(f, h), frequency.summary(f, T)
    print("Linearize:", ours, "analytic:", ref)
    assert ours["bandwidth_hz"] == pytest.approx(ref["bandwidth_hz"],
                                                 rel=0.10)
    assert ours["peak_db"] == pytest.approx(ref["peak_db"], rel=0.10)
    assert 38 < ours["bandwidth_hz"] < 50
    assert 3.0 < ours["peak_db"] < 6.5
    assert 18 < ours["peak_hz"] < 26
    # continuous-time eqs. 2.16-2.19 for reference
    Tc, _ = sd.analytic_closed_loop(f, bcfg, ccfg, discrete=False)
    assert frequency.bandwidth_hz(f, Tc) == pytest.approx(
        ours["bandwidth_hz"], rel=0.10)


def test_analytic_check_detects_a_wrong_gain():
    """Negative check: the same comparison fails when the analytic loop
    uses Kp 20 mA/N instead of 30 (so the test above can fail)."""
    bcfg = _one().linearizable()
    lin = _force_loop_linear(bcfg, _ctl())
    f = np.linspace(0.25, 250, 4000)
    h = frequency.frequency_response(lin, f)
    T, _ = sd.analytic_closed_loop(f, bcfg, _ctl(kp=0.020))
    assert np.max(np.abs(h - T)) > 0.1


def test_gains_port_changes_loop_not_dob():
    """Gains come in on the ``gains`` port (Sec. 2.4.2: retune without
    touching the DOB).  Lower Kd -> lower bandwidth, higher peak, matching
    the analytic loop; the DOB's filter coefficients are gain-free."""
    bcfg = _one().linearizable()
    d, p = sd.make_force_loop(bcfg, _ctl())
    ctx = d.CreateDefaultContext()
    d.GetInputPort("force_desired").FixValue(ctx, [0.0])
    d.GetInputPort("gains").FixValue(ctx, [0.030, 0.002, 0.0])
    lin = frequency.linearize(d, ctx, "force_desired", "actuator_force")
    f = np.linspace(0.25, 250, 4000)
    h = frequency.frequency_response(lin, f)
    T, _ = sd.analytic_closed_loop(f, bcfg, _ctl(kd=0.0))
    np.testing.assert_allclose(h, T, atol=1e-9)
    ref = _force_loop_linear(bcfg, _ctl())
    h_ref = frequency.frequency_response(ref, f)
    assert frequency.summary(f, h)["peak_db"] > (
        frequency.summary(f, h_ref)["peak_db"] + 3)
    ctl = p["controller"]
    assert mut.controller_filters(ctl.config)["inv_plant"][0] == (
        pytest.approx(mut.controller_filters(
            dataclasses.replace(ctl.config, kd=0.0, kp=0.01))["inv_plant"][0]))


# --------------------------------------------------------------------------
# Fig. 2.9: step response vs K_d

def _step(kd, amplitude, t_final=0.3):
    cfg = _one()
    d, _ = sd.make_force_loop(cfg, _ctl(kd=kd))
    n = int(t_final * cfg.rate_hz)
    res = sd.run_experiment(d, "force_desired", np.full(n, amplitude),
                            cfg.rate_hz, ["actuator_force",
                                          "current_demanded"], cfg.rate_hz)
    return res["actuator_force"][:, 0], res["current_demanded"][:, 0]


def test_step_overshoot_falls_with_kd():
    """100 N step, friction/noise/quantization on: overshoot falls for
    K_d = 0, 0.1, 0.25 mA s/N (Fig. 2.9)."""
    over = []
    for kd in (0.0, 0.1e-3, 0.25e-3):
        f, i = _step(kd, 100.0)
        over.append((f.max() - 100.0) / 100.0)
        # saturation only in the first samples (derivative kick), if at all
        assert np.count_nonzero(np.abs(i) >= 10.0) <= 4
    print("100 N step overshoot:", over)
    assert over[0] > over[1] > over[2] > 0


# --------------------------------------------------------------------------
# Fig. 2.11: locked ankle pitch-roll pair

def _ankle_tracking(dob):
    mech = pytest.importorskip("thor_drake.actuation.mechanisms")
    pm = mech.ParallelMechanism(mech.LEFT_ANKLE_PARAMS)
    ccfg = CtlConfig(num_actuators=2, notch_hz=340.0, dob_enabled=dob)
    d, p = sd.make_locked_pair(pm, bank_config=SeaConfig(num_actuators=2),
                               controller_config=ccfg)
    fs, T = 2000.0, 8.0
    t = np.arange(int(T * fs)) / fs
    tau = np.stack([25 * scipy.signal.chirp(t, 0, T, 1.5, phi=-90),
                    0 * t], 1)
    res = sd.run_experiment(d, "torque_desired", tau, fs,
                            ["torque_measured", "torque_true"], 500.0,
                            setup=p["setup"])
    return res["torque_measured"] - res["u"], res["torque_true"] - res["u"]


def test_locked_ankle_dob_halves_pitch_error():
    """25 Nm chirp 0-1.5 Hz on pitch, 0 on roll, friction on (Fig. 2.11):
    RMS pitch error with the DOB at most half of that without, both for
    the measured torque J^T f_lc and the true one; roll error under 0.8 Nm
    with the DOB.  The roll bound is on the true torque: the measured one
    adds the load cells' own noise (2 N RMS + 2.2 N LSB per cell, times the
    4.6 cm roll arm: 0.14 Nm RMS, ~0.5 Nm peaks over 4000 samples), which is
    sensor noise, not a tracking error; its max is printed for the record."""
    e_off, t_off = _ankle_tracking(False)
    e_on, t_on = _ankle_tracking(True)
    rms = lambda x: float(np.sqrt(np.mean(x ** 2)))  # noqa: E731
    print("pitch RMS off/on (measured):", rms(e_off[:, 0]), rms(e_on[:, 0]),
          "true:", rms(t_off[:, 0]), rms(t_on[:, 0]),
          "roll max on (measured/true):", np.abs(e_on[:, 1]).max(),
          np.abs(t_on[:, 1]).max())
    assert rms(e_on[:, 0]) <= 0.5 * rms(e_off[:, 0])
    assert rms(t_on[:, 0]) <= 0.5 * rms(t_off[:, 0])
    assert np.abs(t_on[:, 1]).max() < 0.8
    assert rms(e_on[:, 1]) < 0.8


# --------------------------------------------------------------------------
# Sec. 2.4.2: DOB windup guard

def _windup(guard):
    cfg = _one()
    d, _ = sd.make_force_loop(cfg, _ctl(dob_guard_enabled=guard))
    fs = cfg.rate_hz
    t = np.arange(int(2.0 * fs)) / fs
    fd = np.where((t >= 0.3) & (t < 1.3), 3000.0, 500.0)  # 3 kN > 2266 N
    res = sd.run_experiment(d, "force_desired", fd, fs,
                            ["actuator_force", "disturbance_estimate",
                             "motor_current"], fs)
    return res["t"], res["u"][:, 0], res["actuator_force"][:, 0], res[
        "disturbance_estimate"][:, 0], res["motor_current"][:, 0]


def test_dob_guard_prevents_windup():
    """Current saturated for 1 s: with the 95 % guard the estimate stays
    bounded and tracking recovers within 0.2 s; with the guard disabled the
    estimate winds up and tracking has not recovered."""
    t, fd, f, dh, i = _windup(True)
    sat = (t > 0.35) & (t < 1.3)
    assert np.all(np.abs(i[sat]) >= 9.99)        # saturated the whole second
    assert np.abs(dh[sat]).max() < 50.0          # A, bounded
    assert abs(dh[(t > 1.25) & (t < 1.3)].mean()
               - dh[(t > 0.8) & (t < 0.85)].mean()) < 2.0   # not drifting
    late = t >= 1.5
    assert np.abs(f[late] - fd[late]).max() < 0.05 * 500

    t, fd, f, dh, i = _windup(False)
    assert np.abs(dh[(t > 1.25) & (t < 1.3)]).min() > 500.0   # wound up
    assert np.abs(f[late] - fd[late]).max() > 0.5 * 500


# --------------------------------------------------------------------------
# Energy: undamped swing through the spring

def _swing(cfg, t_final=5.0):
    d, p = sd.make_pendulum_swing(cfg)
    ctx = d.CreateDefaultContext()
    d.GetInputPort("motor_current").FixValue(ctx, [0.0])
    load, bank = p["load"], p["bank"]
    load.GetMyMutableContextFromRoot(ctx).SetDiscreteState([0.5, 0.0])
    bank.set_initial_state(bank.GetMyMutableContextFromRoot(ctx), [0.5], 0.0)
    e0 = p["energy"](ctx)
    sim = Simulator(d, ctx)
    energies = []
    for k in range(1, 101):
        sim.AdvanceTo(k * t_final / 100)
        energies.append(p["energy"](ctx))
    return e0, np.array(energies)


def test_energy_does_not_grow_in_undamped_swing():
    """Rigid pendulum (5 kg at 0.3 m, 0.4 kg m^2) through a 5 cm lever on
    one SEA, b_M = 0, friction off, zero current, released at 0.5 rad:
    total energy (motor KE + spring PE + pendulum KE + gravity PE) stays
    within 0.5 % for 5 s; with Table 2.3 damping it decays (check that the
    energy bookkeeping is sensitive)."""
    undamped = _one(zeta=0.0).linearizable()
    e0, e = _swing(undamped)
    assert e0 == pytest.approx(5 * 9.81 * 0.3 * (1 - math.cos(0.5)))
    assert e.max() < 1.005 * e0
    assert e.min() > 0.995 * e0
    _, e_damped = _swing(_one().linearizable())
    assert e_damped[-1] < 0.9 * e0


# --------------------------------------------------------------------------
# Bad input

@pytest.mark.parametrize("make, word", [
    (lambda: mut.SeaBank(config=_one(rate_hz=0.0)), "rate_hz"),
    (lambda: mut.SeaBank(config=_one(rate_hz=-5.0)), "rate_hz"),
    (lambda: mut.SeaForceController(config=_ctl(rate_hz=0.0)), "rate_hz"),
    (lambda: mut.SeaForceController(config=_ctl(kp=-0.03)), "kp"),
    (lambda: mut.SeaForceController(config=_ctl(ki=float("nan"))), "ki"),
    (lambda: mut.SeaForceController(config=_ctl(kd=float("nan"))), "kd"),
    (lambda: mut.SeaForceController(
        config=_ctl(rate_hz=600.0, notch_hz=340.0)), "notch_hz"),
    (lambda: mut.SeaForceController(config=_ctl(notch_hz=1200.0)),
     "notch_hz"),
    (lambda: mut.SeaBank(config=_one(zeta=float("nan"))), "zeta"),
    (lambda: mut.SeaBank(config=_one(), geometry=mut.LinearGeometry(
        [0.05, 0.05])), "geometry"),
    (lambda: sd.make_force_loop(_one(), _ctl(rate_hz=1000.0)), "rate_hz"),
])
def test_bad_input_raises_at_build_time(make, word):
    with pytest.raises(ThorInputError, match=word):
        make()


def test_good_input_builds():
    """Negative control for the above: the boundary cases that are fine
    build a working controller: its ports, its rate, and, with the state at
    rest, a finite current of the sign of the demanded force."""
    for cfg in (_ctl(kp=0.0, ki=0.0, kd=0.0),
                _ctl(rate_hz=700.0, notch_hz=340.0),
                _ctl(notch_enabled=False, rate_hz=400.0,
                     derivative_cutoff_hz=50.0)):
        c = mut.SeaForceController(config=cfg)
        assert [c.get_input_port(i).get_name()
                for i in range(c.num_input_ports())] == [
            "force_desired", "force_measured", "gains"]
        period = c.GetUniquePeriodicDiscreteUpdateAttribute().period_sec()
        assert period == pytest.approx(1.0 / cfg.rate_hz)
        ctx = c.CreateDefaultContext()
        c.GetInputPort("force_measured").FixValue(ctx, [0.0])
        for f_d in (100.0, -100.0):
            c.GetInputPort("force_desired").FixValue(ctx, [f_d])
            i = c.GetOutputPort("motor_current").Eval(ctx)
            assert np.all(np.isfinite(i))
            assert np.sign(i[0]) == np.sign(f_d)


# --------------------------------------------------------------------------
# Energy: the fixed-base THOR leg stand (Sec. 2.5.2) on the real geometry

def _leg_swing(plant_dt, bank_hz, t_final, sampled_ports=False):
    """Both legs of the ``fixed_leg`` model hanging from the welded pelvis,
    driven by the 12-SEA bank on LegActuation with zero current, b_M = 0,
    friction off; springs preloaded to hold gravity at q0 so the motors
    start in balance; every joint starts at 1 rad/s.  Returns (E0, initial
    kinetic energy, total energy every 50 ms)."""
    from pydrake.multibody.plant import (AddMultibodyPlant,
                                         MultibodyPlantConfig)
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    model = pytest.importorskip("thor_drake.model")
    mech = pytest.importorskip("thor_drake.actuation.mechanisms")
    b = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=plant_dt, discrete_contact_approximation="sap",
        use_sampled_output_ports=sampled_ports), b)
    mi = model.add_thor(plant, "fixed_leg")
    plant.Finalize()
    geom = mech.make_leg_actuation()
    cfg = SeaConfig(zeta=0.0, rate_hz=bank_hz).linearizable()
    bank = b.AddSystem(mut.SeaBank(config=cfg, geometry=geom))
    b.Connect(plant.get_state_output_port(mi),
              bank.GetInputPort("joint_state"))
    b.Connect(bank.GetOutputPort("joint_torque"),
              plant.get_actuation_input_port(mi))
    zero = b.AddSystem(ConstantVectorSource(np.zeros(12)))
    b.Connect(zero.get_output_port(), bank.GetInputPort("motor_current"))
    d = b.Build()
    ctx = d.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    bc = bank.GetMyMutableContextFromRoot(ctx)
    q0 = np.zeros(12)
    for name, val in (("l_hip_pitch", -0.3), ("l_knee_pitch", 0.4),
                      ("l_ankle_pitch", 0.2), ("r_hip_roll", -0.1)):
        q0[conventions.LEG_JOINTS.index(name)] = val
    plant.SetPositions(pc, mi, q0)
    plant.SetVelocities(pc, mi, np.full(12, 1.0))
    hold = geom.forces_from_torques(
        q0, -plant.CalcGravityGeneralizedForces(pc))
    bank.set_initial_state(bc, q0, hold)

    def energy():
        x = bc.get_discrete_state(0).CopyToVector()
        f = cfg.spring_stiffness * (x[:12] - geom.lengths(
            plant.GetPositions(pc, mi)))
        return (plant.CalcKineticEnergy(pc) + plant.CalcPotentialEnergy(pc)
                + 0.5 * cfg.mass * x[12:] @ x[12:]
                + 0.5 * f @ f / cfg.spring_stiffness)

    e0, ke0 = energy(), plant.CalcKineticEnergy(pc)
    sim = Simulator(d, ctx)
    out = []
    for k in range(1, int(round(t_final / 0.05)) + 1):
        sim.AdvanceTo(k * 0.05)
        out.append(energy())
    return e0, ke0, np.array(out)


def test_energy_does_not_grow_in_undamped_leg_swing():
    """Fixed-base THOR leg stand, plant step = bank period (0.5 ms, 2 kHz,
    unsampled plant output ports): over 3 s the total energy never rises
    by more than 2 % of the initial swing (kinetic) energy, and loses at
    most 20 % of it (SAP's own slight dissipation).  The stiff ankle modes
    (k_S J^T J on a 4-8 g m^2 foot: ~150 Hz) make this a real test: the
    same swing with Drake's default sampled output ports (the spring then
    sees a stale joint state) gains more than half the swing energy in
    2 s."""
    e0, ke0, e = _leg_swing(5e-4, 2000.0, 3.0)
    print("leg swing 0.5 ms / 2 kHz: E0 %.3f J, KE0 %.3f J, max rise %.4f J,"
          " max fall %.4f J" % (e0, ke0, (e - e0).max(), (e0 - e).max()))
    assert ke0 > 3.0
    assert (e - e0).max() < 0.02 * ke0
    assert (e0 - e).max() < 0.20 * ke0
    e0, ke0, e = _leg_swing(5e-4, 2000.0, 2.0, sampled_ports=True)
    print("sampled output ports: max rise %.4f J" % (e - e0).max())
    assert not np.all(np.isfinite(e)) or (e - e0).max() > 0.5 * ke0


@pytest.mark.slow
def test_leg_swing_with_1ms_plant():
    """A 1 ms plant with a 1 kHz bank is as good as the matched 0.5 ms
    case.  A 1 ms plant under a 2 kHz bank (multi-rate) slowly gains
    energy; measured and printed here, explained in docs/sea.md."""
    e0, ke0, e = _leg_swing(1e-3, 1000.0, 3.0)
    print("leg swing 1 ms / 1 kHz: max rise %.4f J of KE0 %.3f J" % (
        (e - e0).max(), ke0))
    assert (e - e0).max() < 0.02 * ke0
    e0, ke0, e = _leg_swing(1e-3, 2000.0, 3.0)
    print("leg swing 1 ms / 2 kHz (multi-rate): rise after 3 s %.4f J" % (
        e[-1] - e0))


# --------------------------------------------------------------------------
# CLI

def test_cli_bode_json(capsys, tmp_path):
    import json

    from thor_drake import cli

    out = tmp_path / "bode.png"
    assert cli.main(["sea", "bode", "--closed-loop", "--plot", str(out),
                     "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["bandwidth_hz"] == pytest.approx(
        res["analytic_bandwidth_hz"], rel=1e-6)
    assert {"peak_db", "peak_hz", "phase_margin_deg"} <= set(res)
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert cli.main(["sea", "bode", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["dc_gain_n_per_a"] == pytest.approx(K_F, rel=1e-9)
    assert res["omega_n_hz"] == pytest.approx(OMEGA_N_HZ, rel=0.01)
    assert res["zeta"] == pytest.approx(ZETA, rel=0.01)


def test_cli_bad_input_exit_code(capsys, tmp_path):
    from thor_drake import cli

    assert cli.main(["sea", "bode", "--closed-loop", "--notch-hz",
                     "1500"]) == 2
    assert "notch_hz" in capsys.readouterr().err
    assert cli.main(["sea", "sysid", "--duration", "-1"]) == 2
    assert cli.main(["sea", "bode", "--plot",
                     str(tmp_path / "no" / "x.png")]) == 2
