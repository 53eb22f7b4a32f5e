"""Faults that reach the controller, fault counters, the push application
point and the actuator limits (speed, continuous rating)."""

from pathlib import Path

import numpy as np
import pytest

from thor_drake.errors import ThorInputError
from thor_drake.estimation import state_estimator as est_mod
from thor_drake.scenario import load_scenario

DIAGRAMS = Path(__file__).resolve().parent.parent / "diagrams"

#: Short runs: steady-state metrics from t = 0.
NO_SETTLE = "metrics.settle_time_s=0"


@pytest.fixture(scope="module")
def cm():
    from thor_drake.control.wbc import ControllerModel

    return ControllerModel()


# ---------------------------------------------------------------------------
# NaN estimate: lasts until the 150 Hz controller has seen it

def _estimator_seen_by_150hz_reader(cm, config, t_end):
    """Runs the estimator alone with a 150 Hz zero-order hold reading its
    output (the controller's sampling); returns the held samples."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import VectorLogSink, ZeroOrderHold

    b = DiagramBuilder()
    est = b.AddSystem(est_mod.StateEstimator(config=config,
                                             controller_model=cm))
    n = cm.nq + cm.nv
    zoh = b.AddSystem(ZeroOrderHold(1.0 / 150.0, n))
    b.Connect(est.GetOutputPort("state_estimated"), zoh.get_input_port())
    log = b.AddSystem(VectorLogSink(n, 1.0 / 150.0))
    b.Connect(zoh.get_output_port(), log.get_input_port())
    for name in ("joint_position_measured", "joint_velocity_estimated",
                 "imu_orientation", "imu_angular_velocity", "support_state",
                 "qdd_optimized"):
        b.ExportInput(est.GetInputPort(name), name)
    d = b.Build()
    ctx = d.CreateDefaultContext()
    x_true = cm.default_state()
    d.GetInputPort("joint_position_measured").FixValue(ctx, x_true[cm.qi])
    for name, size in (("joint_velocity_estimated", 30),
                       ("imu_angular_velocity", 3), ("qdd_optimized", 36)):
        d.GetInputPort(name).FixValue(ctx, np.zeros(size))
    d.GetInputPort("imu_orientation").FixValue(ctx, [1.0, 0, 0, 0])
    d.GetInputPort("support_state").FixValue(ctx, [1.0, 1.0])
    Simulator(d, ctx).AdvanceTo(t_end)
    return log.FindLog(ctx).data()


@pytest.mark.parametrize("t", [0.01, 0.02, 0.03, 0.04, 0.05, 0.07, 0.1])
def test_nan_estimate_is_seen_by_a_150hz_reader(cm, t):
    """Whatever the phase of the 150 Hz reader against the 500 Hz
    estimator, the injected NaN is held by at least one reader sample, and
    the estimate is finite again afterwards."""
    cfg = est_mod.KalmanEstimator(inject_nan_at_s=t)
    data = _estimator_seen_by_150hz_reader(cm, cfg, t + 0.03)
    bad = ~np.all(np.isfinite(data), axis=0)
    assert 1 <= bad.sum() <= 2
    assert np.all(np.isfinite(data[:, -1]))


def test_one_tick_nan_is_missed_at_some_phases(cm):
    """The old one-tick fault (2 ms) is missed by the 150 Hz reader at
    most injection times: the check above is sensitive to the duration."""
    missed = 0
    for t in (0.01, 0.02, 0.03, 0.04, 0.05):
        cfg = est_mod.KalmanEstimator(inject_nan_at_s=t,
                                      inject_nan_duration_s=0.002)
        data = _estimator_seen_by_150hz_reader(cm, cfg, t + 0.03)
        missed += bool(np.all(np.isfinite(data)))
    assert missed >= 2


def test_nan_window_rounds_up_to_estimator_ticks():
    w = est_mod.nan_window(est_mod.KalmanEstimator(inject_nan_at_s=0.5))
    assert w[1] - w[0] == pytest.approx(4 * 0.002)   # 6.67 ms -> 4 ticks
    w = est_mod.nan_window(est_mod.KalmanEstimator(
        inject_nan_at_s=0.5, inject_nan_duration_s=0.004))
    assert w[1] - w[0] == pytest.approx(2 * 0.002)
    assert est_mod.nan_window(est_mod.KalmanEstimator()) is None


@pytest.mark.parametrize("key, value", [
    ("inject_nan_duration_s", "0"), ("inject_nan_duration_s", "-1"),
    ("inject_nan_duration_s", ".nan"), ("inject_nan_at_s", ".nan")])
def test_bad_fault_settings_name_the_key(key, value):
    from thor_drake.builder import build_diagram

    with pytest.raises(ThorInputError, match=f"controller.estimator.{key}"):
        s = load_scenario(DIAGRAMS / "stand_double.yaml", overrides=[
        NO_SETTLE,
            f"controller.estimator.{key}={value}"])
        build_diagram(s)


@pytest.mark.parametrize("t", [0.1, 0.2, 0.5, 0.7, 1.0])
def test_nan_estimate_counted_as_fallback_and_robot_stands(t):
    """stand_double with a NaN estimate at t: the WBC's fallback count
    (qp_failures, STATUS_BAD_STATE) goes up by one, no setpoint is
    rejected and THOR keeps standing."""
    from thor_drake.run import run

    s = load_scenario(DIAGRAMS / "stand_double.yaml", overrides=[
        NO_SETTLE,
        f"controller.estimator.inject_nan_at_s={t}"])
    m = run(scenario=s, duration=t + 0.3).metrics
    assert m["qp_failures"] >= 1
    assert m["qp_status_counts"].get("2", 0) >= 1
    assert m["rejected_setpoints"] == 0
    assert not m["fell"]


# ---------------------------------------------------------------------------
# Bus: lost frames counted apart from rejected setpoints

def _bus_with_source(values, drop_probability, seed=0, duration=0.1):
    from pydrake.common import RandomDistribution, RandomGenerator
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, RandomSource

    from thor_drake.actuation.bus import CanBus, CanBusConfig

    b = DiagramBuilder()
    bus = b.AddSystem(CanBus(signals=[("x", 2, 0.0)], config=CanBusConfig(
        drop_probability=drop_probability)))
    b.Connect(b.AddSystem(ConstantVectorSource(values)).get_output_port(),
              bus.GetInputPort("x"))
    if drop_probability > 0:
        u = b.AddSystem(RandomSource(RandomDistribution.kUniform, 1, 0.002))
        b.Connect(u.get_output_port(), bus.GetInputPort("uniform_sample"))
    else:
        b.Connect(b.AddSystem(ConstantVectorSource([1.0])).get_output_port(),
                  bus.GetInputPort("uniform_sample"))
    d = b.Build()
    sim = Simulator(d)
    d.SetRandomContext(sim.get_mutable_context(), RandomGenerator(seed))
    sim.AdvanceTo(duration)
    ctx = bus.GetMyContextFromRoot(sim.get_context())
    return (bus.GetOutputPort("frames_dropped").Eval(ctx)[0],
            bus.GetOutputPort("frames_rejected").Eval(ctx)[0],
            bus.GetOutputPort("x").Eval(ctx))


def test_bus_counts_corrupt_frames_as_rejected_not_lost():
    """Non-finite frames: rejected (last frame held), none lost; a lossy
    link with finite frames: lost, none rejected."""
    dropped, rejected, x = _bus_with_source([np.nan, 1.0], 0.0)
    assert dropped == 0 and rejected >= 50
    np.testing.assert_array_equal(x, [0.0, 0.0])
    dropped, rejected, x = _bus_with_source([2.0, 1.0], 0.3)
    assert dropped >= 5 and rejected == 0
    np.testing.assert_array_equal(x, [2.0, 1.0])


def test_lost_bus_frames_are_not_rejected_setpoints():
    """stand_double through the SEAs over a lossy bus (10 % of the frames
    lost): the losses are counted in bus_frames_dropped, not in
    rejected_setpoints; lossless and ideal actuation lose none."""
    from thor_drake.run import run

    s = load_scenario(DIAGRAMS / "stand_double_sea.yaml", overrides=[
        NO_SETTLE,
        "actuation.bus.drop_probability=0.1"])
    m = run(scenario=s, duration=0.3).metrics
    assert m["bus_frames_dropped"] >= 3
    assert m["rejected_setpoints"] == 0
    assert not m["fell"]
    m = run(scenario=load_scenario(DIAGRAMS / "stand_double_sea.yaml",
                                  overrides=[NO_SETTLE]),
            duration=0.05).metrics
    assert m["bus_frames_dropped"] == 0
    m = run(scenario=load_scenario(DIAGRAMS / "stand_double.yaml",
                                  overrides=[NO_SETTLE]),
            duration=0.05).metrics
    assert m["bus_frames_dropped"] == 0 and m["rejected_setpoints"] == 0


# ---------------------------------------------------------------------------
# Push: a force at a point of the body

def _push_rate_of_momentum(point_m, force_n):
    """THOR floating at rest, no gravity, no contact, pushed at ``point_m``
    of the torso (station PushForce): returns (hdot about the CoM
    [angular; linear], p_WQ, p_WCcm) from the plant's accelerations."""
    from pydrake.multibody.plant import AddMultibodyPlant, \
        MultibodyPlantConfig
    from pydrake.systems.framework import DiagramBuilder

    from thor_drake import model
    from thor_drake.station import PushForce

    b = DiagramBuilder()
    plant, _ = AddMultibodyPlant(MultibodyPlantConfig(time_step=0.0), b)
    mi = model.add_thor(plant, "controller")
    plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, 0.0])
    plant.Finalize()
    torso = plant.GetBodyByName("torso", mi)
    push = b.AddSystem(PushForce(body_index=torso.index(), time_s=0.0,
                                 duration_s=1.0, force_n=force_n,
                                 point_m=point_m))
    b.Connect(push.get_output_port(),
              plant.get_applied_spatial_force_input_port())
    d = b.Build()
    ctx = d.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    jm = model.JointMap.make(plant, model_instance=mi)
    q = plant.GetPositions(pc)
    q[jm.q_index] = model.nominal_joint_positions()
    plant.SetPositions(pc, q)
    vdot = plant.get_generalized_acceleration_output_port().Eval(pc)
    M = plant.CalcMassMatrix(pc)
    p_com = plant.CalcCenterOfMassPositionInWorld(pc)
    pelvis = plant.GetBodyByName("pelvis", mi)
    r = p_com - pelvis.EvalPoseInWorld(pc).translation()
    S = np.eye(6)
    S[0:3, 3:6] = -np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]],
                             [-r[1], r[0], 0]])
    hdot = S @ M[0:6] @ vdot      # v = 0: no Adot v term
    p_WQ = torso.EvalPoseInWorld(pc) @ np.asarray(point_m, float)
    return hdot, p_WQ, p_com


def test_push_moment_about_the_com_follows_the_point():
    """The centroidal momentum rate of a pushed floating THOR is exactly
    the force and its moment (p_Q - p_com) x F: a forward push at chest
    height on the back pitches it forward ~3.5x harder than one at the
    torso origin."""
    from thor_drake.scenario import TORSO_PUSH_POINT_M

    F = np.array([200.0, 0.0, 0.0])
    moments = {}
    for name, point in (("origin", (0.0, 0.0, 0.0)),
                        ("chest", TORSO_PUSH_POINT_M)):
        hdot, p_Q, p_com = _push_rate_of_momentum(point, F)
        np.testing.assert_allclose(hdot[3:6], F, atol=1e-8)
        np.testing.assert_allclose(hdot[0:3], np.cross(p_Q - p_com, F),
                                   atol=1e-8)
        moments[name] = hdot[1]
    assert moments["origin"] > 0              # pitches forward
    assert moments["chest"] > 3 * moments["origin"]


def test_default_push_point_is_the_torso_back_at_chest_height():
    """The default point lies on the back face of the torso box (the
    torso's visual geometry), in its upper half; other bodies default to
    their origin."""
    from pydrake.geometry import Role
    from pydrake.multibody.plant import AddMultibodyPlant, \
        MultibodyPlantConfig
    from pydrake.systems.framework import DiagramBuilder

    from thor_drake import model
    from thor_drake.scenario import Push, TORSO_PUSH_POINT_M, push_point

    plant, sg = AddMultibodyPlant(MultibodyPlantConfig(), DiagramBuilder())
    mi = model.add_thor(plant, "sim")
    plant.Finalize()
    torso = plant.GetBodyByName("torso", mi)
    inspector = sg.model_inspector()
    (gid,) = inspector.GetGeometries(
        plant.GetBodyFrameIdOrThrow(torso.index()), Role.kIllustration)
    box = inspector.GetShape(gid)
    X = inspector.GetPoseInFrame(gid)
    lo = X.translation() - 0.5 * box.size()     # size: [x, y, z]
    hi = lo + box.size()
    p = np.array(TORSO_PUSH_POINT_M)
    assert p[0] == pytest.approx(lo[0])           # on the back face
    assert p[1] == pytest.approx(X.translation()[1])
    assert X.translation()[2] < p[2] < hi[2]      # upper half: the chest
    assert push_point(Push()) == TORSO_PUSH_POINT_M
    assert push_point(Push(body="pelvis")) == (0.0, 0.0, 0.0)
    assert push_point(Push(point_m=[0.1, 0, 0.2])) == (0.1, 0.0, 0.2)


@pytest.mark.parametrize("value, word", [
    ("[0.1, 0.0]", "point_m"), ("[0.0, 0.0, 1.5]", "within 1 m"),
    ("[0.0, .nan, 0.0]", "point_m")])
def test_bad_push_point_names_the_key(value, word):
    with pytest.raises(ThorInputError, match=word):
        load_scenario(DIAGRAMS / "stand_single.yaml",
                      overrides=[f"push.point_m={value}"])


def test_station_applies_the_push_at_its_point():
    """The station's push source carries the scenario's point (default:
    the torso's back at chest height) and the force only in its window."""
    from thor_drake.scenario import TORSO_PUSH_POINT_M
    from thor_drake.station import make_station

    for overrides, point in (([], TORSO_PUSH_POINT_M),
                             (["push.point_m=[0.0, 0.1, 0.2]"],
                              (0.0, 0.1, 0.2))):
        s = load_scenario(DIAGRAMS / "stand_single.yaml",
                          overrides=overrides)
        station, _ = make_station(s)
        push = station.GetSubsystemByName("push")
        ctx = push.CreateDefaultContext()
        for t, force in ((4.99, 0.0), (5.05, 200.0), (5.1, 0.0)):
            ctx.SetTime(t)
            (f,) = push.get_output_port().Eval(ctx)
            np.testing.assert_allclose(f.p_BoBq_B, point)
            np.testing.assert_allclose(f.F_Bq_W.translational(),
                                       [force, 0.0, 0.0])
            np.testing.assert_allclose(f.F_Bq_W.rotational(), 0.0)


def _response_to_push(point, impulse_ns=8.0):
    """stand_double pushed forward at 0.3 s for 0.1 s at ``point`` of the
    torso: (largest forward torso pitch change (rad), largest centroidal
    angular momentum about y (N m s), metrics), true state, to 0.6 s."""
    from thor_drake.run import run
    from thor_drake.scenario import Push

    s = load_scenario(DIAGRAMS / "stand_double.yaml",
                                  overrides=[NO_SETTLE])
    s.push = Push(time_s=0.3, duration_s=0.1, point_m=list(point),
                  force_n=[impulse_ns / 0.1, 0.0, 0.0])
    r = run(scenario=s, duration=0.6)
    plant = r.built.info.plant
    ctx = plant.CreateDefaultContext()
    log = r.built.loggers["state"].FindLog(r.context)
    torso = plant.GetBodyByName("torso")
    pitch, h_y = [], []
    for x in log.data().T:
        plant.SetPositionsAndVelocities(ctx, x)
        R = torso.EvalPoseInWorld(ctx).rotation().matrix()
        pitch.append(np.arctan2(-R[2, 0], R[2, 2]))   # about world y
        h_y.append(plant.CalcSpatialMomentumInWorldAboutPoint(
            ctx, plant.CalcCenterOfMassPositionInWorld(ctx)).rotational()[1])
    t = log.sample_times()
    pitch, h_y = np.array(pitch), np.array(h_y)
    after = t >= 0.3
    return (np.max(pitch[after]) - pitch[~after][-1], np.max(h_y[after]),
            r.metrics)


def test_push_at_chest_height_pitches_the_torso_forward():
    """stand_double, 8 N s forward.  At the torso origin (12 cm above the
    CoM) the push gives little angular momentum and the controller leans
    the torso back; on the back at chest height (42 cm above the CoM) the
    angular momentum about the CoM is several times larger and the torso
    pitches forward."""
    from thor_drake.scenario import TORSO_PUSH_POINT_M

    pitch0, h0, m0 = _response_to_push((0.0, 0.0, 0.0))
    pitch1, h1, m1 = _response_to_push(TORSO_PUSH_POINT_M)
    assert not m0["fell"] and not m1["fell"]
    assert pitch1 > 0.01 and pitch1 > pitch0 + 0.01
    assert h1 > 2 * h0 > 0


# ---------------------------------------------------------------------------
# SEA speed limit

def _sea_against_moving_joint(speed_limit, actuator_speed=0.24,
                              t_final=0.3):
    """One SEA (force loop, friction and current limit on) commanded to
    zero force while its joint is driven at a constant speed: the motor
    must run at ``actuator_speed`` (m/s) to keep the spring unloaded.
    Returns the motor-side velocity and the spring force per 2 kHz step
    after 0.1 s."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.trajectories import PiecewisePolynomial
    from pydrake.systems.primitives import TrajectorySource

    from thor_drake.actuation import sea

    lever = 0.05
    w = actuator_speed / lever
    bcfg = sea.SeaConfig(num_actuators=1, speed_limit_enabled=speed_limit)
    b = DiagramBuilder()
    bank = b.AddSystem(sea.SeaBank(bcfg, sea.LinearGeometry([lever])))
    ctl = b.AddSystem(sea.SeaForceController(
        sea.SeaForceControllerConfig(num_actuators=1)))
    joint = b.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(
        [0.0, 1.0], np.array([[0.0, w], [w, w]]))))
    b.Connect(joint.get_output_port(), bank.GetInputPort("joint_state"))
    b.Connect(bank.GetOutputPort("load_cell_force"),
              ctl.GetInputPort("force_measured"))
    b.Connect(ctl.GetOutputPort("motor_current"),
              bank.GetInputPort("motor_current"))
    d = b.Build()
    ctx = d.CreateDefaultContext()
    ctl.GetInputPort("force_desired").FixValue(
        ctl.GetMyMutableContextFromRoot(ctx), [0.0])
    sim = Simulator(d, ctx)
    v, f = [], []
    for k in range(int(0.1 * bcfg.rate_hz), int(t_final * bcfg.rate_hz)):
        sim.AdvanceTo(k / bcfg.rate_hz)
        bc = bank.GetMyContextFromRoot(ctx)
        v.append(bc.get_discrete_state(0).get_value()[1])
        f.append(bank.GetOutputPort("actuator_force").Eval(bc)[0])
    return np.array(v), np.array(f)


def test_sea_speed_limit_caps_the_motor_speed():
    """Zero force commanded while the joint moves the actuator at
    0.24 m/s: unlimited, the motor follows (the force loop keeps the
    spring within a few hundred N); with the 0.2 m/s speed limit
    (Sec. 2.3.1) the motor stays at 0.2 m/s, falls behind, and the spring
    force grows at k_S times the 0.04 m/s shortfall."""
    from thor_drake.actuation.mechanisms import ACTUATOR_MAX_SPEED_M_S

    v_lim, f_lim = _sea_against_moving_joint(True)
    v_free, f_free = _sea_against_moving_joint(False)
    assert ACTUATOR_MAX_SPEED_M_S == 0.2
    assert np.max(np.abs(v_lim)) <= 0.2 + 1e-12
    assert np.max(np.abs(v_free)) > 0.23
    assert np.max(np.abs(f_free[-100:])) < 500.0
    assert np.max(np.abs(f_lim[-100:])) > 2000.0


def test_sea_speed_limit_is_validated_and_off_when_linearizable():
    from thor_drake.actuation import sea

    assert sea.SeaConfig().speed_limit_enabled
    assert not sea.SeaConfig().linearizable().speed_limit_enabled
    with pytest.raises(ThorInputError, match="max_speed"):
        sea.SeaConfig(max_speed=0.0).validate()


# ---------------------------------------------------------------------------
# Continuous force rating (Table 2.2: 640 N)

def test_rating_monitor_counts_time_above_640n():
    """A force ramp 0 -> 1280 N over 1 s on actuator 0 (-ramp on 1) is
    above 640 N for the last 0.5 s; peak 1280 N.  Counted per 2 ms
    sample, so within one sample."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    from thor_drake.actuation.ratings import ActuatorRatingMonitor

    b = DiagramBuilder()
    end = np.zeros((12, 1))
    end[0], end[1] = 1280.0, -1280.0
    src = b.AddSystem(TrajectorySource(PiecewisePolynomial.FirstOrderHold(
        [0.0, 1.0], np.hstack([np.zeros((12, 1)), end]))))
    mon = b.AddSystem(ActuatorRatingMonitor(period=0.002))
    b.Connect(src.get_output_port(), mon.GetInputPort("actuator_force"))
    d = b.Build()
    sim = Simulator(d)
    sim.AdvanceTo(1.0)
    ctx = mon.GetMyContextFromRoot(sim.get_context())
    over = mon.GetOutputPort("actuator_over_rating_s").Eval(ctx)
    peak = mon.GetOutputPort("actuator_force_peak_n").Eval(ctx)
    np.testing.assert_allclose(over[:2], 0.5, atol=0.0021)
    np.testing.assert_array_equal(over[2:], 0.0)
    np.testing.assert_allclose(peak[:2], 1280.0, atol=3.0)


def test_rating_monitor_forces_from_joint_torques():
    """With the leg mechanisms, the forces are J^-T tau: J^T f gives the
    torques back."""
    from thor_drake import model
    from thor_drake.actuation.mechanisms import make_leg_actuation
    from thor_drake.actuation.ratings import ActuatorRatingMonitor

    geometry = make_leg_actuation()
    mon = ActuatorRatingMonitor(period=0.002, geometry=geometry)
    ctx = mon.CreateDefaultContext()
    q = model.nominal_joint_positions()[:12]
    tau = np.linspace(-80.0, 120.0, 12)
    mon.GetInputPort("joint_position").FixValue(ctx, q)
    mon.GetInputPort("joint_torque").FixValue(ctx, tau)
    f = mon.forces(ctx)
    np.testing.assert_allclose(geometry.jacobian(q).T @ f, tau, atol=1e-9)
    assert np.max(np.abs(f)) > 640.0      # 120 N m on the ankle


def test_single_support_works_the_stance_leg_above_its_rating():
    """stand_single to 3 s (the left foot unloaded from 1.8 s, lifted by
    3 s): the stance (right) hip actuator 1 and knee actuator work above
    640 N for a nonzero time, the swing leg's do not; 1 s of stand_double
    stays below the rating everywhere."""
    from thor_drake.run import run

    s = load_scenario(DIAGRAMS / "stand_single.yaml",
                                  overrides=[NO_SETTLE])
    s.push = None
    m = run(scenario=s, duration=3.0).metrics
    over = m["actuator_over_rating_s"]
    assert over["r_hip_act1"] > 0.2 and over["r_knee_pitch_act"] > 0.2
    assert over["l_hip_act1"] == 0 and over["l_knee_pitch_act"] == 0
    assert m["actuator_over_rating_max_s"] == max(over.values())
    assert m["actuator_force_peak_n"]["r_hip_act1"] > 640.0
    m = run(scenario=load_scenario(DIAGRAMS / "stand_double.yaml",
                                  overrides=[NO_SETTLE]),
            duration=1.0).metrics
    assert m["actuator_over_rating_max_s"] == 0.0
    assert 400.0 < m["actuator_force_peak_n"]["r_knee_pitch_act"] < 640.0


def test_sea_rating_reads_the_spring_forces():
    """Through the SEAs the monitor reads the bank's spring forces: after
    0.3 s of stand_double each knee SEA carries about half the body's
    share, like the ideal J^-T tau (~570 N)."""
    from thor_drake.run import run

    s = load_scenario(DIAGRAMS / "stand_double_sea.yaml",
                                  overrides=[NO_SETTLE])
    r = run(scenario=s, duration=0.3)
    bank = r.built.info.sea_chain.bank
    f = bank.GetOutputPort("actuator_force").Eval(
        bank.GetMyContextFromRoot(r.context))
    names = list(r.metrics["actuator_force_peak_n"])
    knee = names.index("r_knee_pitch_act")
    assert 400.0 < abs(f[knee]) < 800.0
    # The peak is over the 2 ms samples, which include the landing.
    assert r.metrics["actuator_force_peak_n"]["r_knee_pitch_act"] > \
        abs(f[knee])


# ---------------------------------------------------------------------------
# Sensor dropouts: a lost frame holds the group's previous sample

def _station_sensor_trace(p, ticks=60):
    """The station alone (no controller, THOR falling freely 1 m above the
    ground, so the plant moves the same with or without dropouts): its
    sensor outputs in the middle of each 500 Hz tick."""
    from pydrake.common import RandomGenerator
    from pydrake.systems.analysis import Simulator

    from thor_drake import model
    from thor_drake.station import make_station

    s = load_scenario(DIAGRAMS / "stand_double.yaml", overrides=[
        f"sensors.dropout_probability={p}"])
    station, info = make_station(s)
    sim = Simulator(station)
    ctx = sim.get_mutable_context()
    station.SetRandomContext(ctx, RandomGenerator(s.random_seed))
    for i in range(station.num_input_ports()):
        port = station.get_input_port(i)
        port.FixValue(ctx, np.zeros(port.size()))
    q0 = model.nominal_joint_positions(s.initial.crouch_rad)
    model.set_standing_state(
        info.plant, info.plant.GetMyMutableContextFromRoot(ctx), q0,
        model_instance=info.robot_instance, ground_height=0.0,
        drop_height=1.0)
    names = ("joint_position_measured", "imu_angular_velocity",
             "foot_wrench_left", "foot_wrench_right")
    period = 1.0 / s.sensors.rate_hz
    out = {n: [] for n in names}
    for k in range(ticks):
        sim.AdvanceTo((k + 0.5) * period)
        for n in names:
            out[n].append(station.GetOutputPort(n).Eval(ctx).copy())
    dropped = station.GetOutputPort("sensor_frames_dropped").Eval(ctx)
    return {n: np.array(v) for n, v in out.items()}, dropped


def test_sensor_dropouts_hold_the_last_frame_and_keep_the_noise_draws():
    """Each group (joints, AHRS, each F/T) is lost on its own draws; a lost
    frame repeats the group's previous output, a delivered one is exactly
    the lossless run's (the dropout source does not move the noise
    source's seed)."""
    ref, none = _station_sensor_trace(0.0)
    np.testing.assert_array_equal(none, np.zeros(4))
    out, dropped = _station_sensor_trace(0.4)
    names = ("joint_position_measured", "imu_angular_velocity",
             "foot_wrench_left", "foot_wrench_right")
    held_counts = []
    for n in names:
        a, r = out[n], ref[n]
        np.testing.assert_array_equal(a[0], r[0])   # never the first
        fresh = np.all(a[1:] == r[1:], axis=1)
        held = np.all(a[1:] == a[:-1], axis=1)
        assert np.all(fresh | held), n
        held_counts.append(int(np.sum(held & ~fresh)))
    # 59 draws each at 0.4: 23.6 expected, 3.8 sd.
    assert np.all((dropped >= 10) & (dropped <= 38)), dropped
    # The noisy groups never repeat by themselves: every held frame is
    # a counted loss (the joint encoders can repeat a quantized value).
    assert held_counts[1:] == [int(d) for d in dropped[1:]]
    assert len(set(dropped.tolist())) > 1        # independent draws


@pytest.mark.parametrize("value", ["1.0", "-0.1", "nan"])
def test_bad_sensor_dropout_probability_names_the_key(value):
    with pytest.raises(ThorInputError, match="sensors.dropout_probability"):
        load_scenario(DIAGRAMS / "stand_double.yaml", overrides=[
            f"sensors.dropout_probability={value}"])


def test_sensor_dropouts_are_counted_in_the_metrics():
    from thor_drake.run import run

    m = run(scenario=load_scenario(DIAGRAMS / "stand_double.yaml", overrides=[
        NO_SETTLE, "sensors.dropout_probability=0.2"]), duration=0.2).metrics
    # 4 groups x 99 draws at 0.2: 79 expected, 8 sd.
    assert 40 <= m["sensor_frames_dropped"] <= 120
    assert not m["fell"]
