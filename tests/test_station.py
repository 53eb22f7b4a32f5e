"""The station: ports, sensor models, ideal actuation and the stand check."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from thor_drake import conventions as cv
from thor_drake import model
from thor_drake.errors import ThorInputError
from thor_drake.builder import build_diagram, set_initial_conditions
from thor_drake.run import GRAVITY, run
from thor_drake.scenario import load_scenario
from thor_drake.station import make_station, quiet_drake_warnings

from pathlib import Path

STAND = Path(__file__).resolve().parent.parent / "diagrams" / "stand.yaml"


@pytest.fixture(scope="module")
def stand_run():
    """The stand scenario for 5 s (noise on)."""
    return run(scenario=load_scenario(STAND), duration=5.0)


def test_station_ports():
    station, info = make_station(load_scenario(STAND))
    assert station.get_name() == "station"
    sizes = {"joint_position_desired": 30, "joint_velocity_desired": 30,
             "joint_torque_feedforward": 30, "joint_stiffness": 30,
             "joint_damping": 30}
    for name, size in sizes.items():
        assert station.GetInputPort(name).size() == size
    sizes = {"joint_position_measured": 30, "joint_velocity_estimated": 30,
             "joint_torque_estimated": 30, "imu_orientation": 4,
             "imu_angular_velocity": 3, "foot_wrench_left": 6,
             "foot_wrench_right": 6,
             "plant_state_true": info.plant.num_multibody_states()}
    for name, size in sizes.items():
        assert station.GetOutputPort(name).size() == size
    assert station.HasOutputPort("contact_results")


def test_stand_holds_the_weight_and_does_not_fall(stand_run):
    """After settling, the summed vertical contact force equals m g within
    2% and THOR has not fallen after 5 s."""
    m = stand_run.metrics
    assert not m["fell"]
    assert m["sim_time_s"] == pytest.approx(5.0)
    assert m["contact_force_z_over_weight"] == pytest.approx(1.0, abs=0.02)
    assert m["pelvis_height_final_m"] > 0.7


def test_foot_sensors_measure_the_weight_above_them(stand_run):
    """The F/T wrenches (ground side on the foot, sole frame) carry the
    weight of everything above the sensors: (m - soles) g, split between
    the feet; the CoP lies inside each sole."""
    built, ctx = stand_run.built, stand_run.context
    plant = built.info.plant
    soles = sum(plant.GetBodyByName(cv.SOLE_BODIES[f]).default_mass()
                for f in cv.FEET)
    mass = plant.CalcTotalMass(plant.CreateDefaultContext(),
                               [built.info.robot_instance])
    logs = {f: built.loggers[f"wrench_{f}"].FindLog(ctx) for f in cv.FEET}
    t = logs["left"].sample_times()
    late = t > 2.0
    fz = sum(logs[f].data()[5, late] for f in cv.FEET)
    assert np.mean(fz) == pytest.approx((mass - soles) * GRAVITY, rel=0.02)
    for f in cv.FEET:
        w = logs[f].data()[:, late].mean(axis=1)
        assert w[5] > 0.3 * (mass - soles) * GRAVITY
        # CoP in the sole plane (the sensor is 0.035 m above the sole).
        h = 0.035
        cop_x = (-w[1] - h * w[3]) / w[5]
        cop_y = (w[0] - h * w[4]) / w[5]
        assert -0.09 < cop_x < 0.16 and abs(cop_y) < 0.07


def _station_context(noise, seed=0, overrides=()):
    """The stand diagram ready to simulate, as run() prepares it: the random
    context first (it resets every state, the plant's included), then the
    initial conditions."""
    from pydrake.common import RandomGenerator

    scenario = load_scenario(STAND, overrides=[f"sensors.noise={noise}",
                                               *overrides])
    built = build_diagram(scenario)
    with quiet_drake_warnings():
        simulator = Simulator(built.diagram)
    ctx = simulator.get_mutable_context()
    built.diagram.SetRandomContext(ctx, RandomGenerator(seed))
    set_initial_conditions(built, ctx)
    return built, simulator, ctx


def test_encoders_are_quantized_to_15_bits_and_imu_matches_truth():
    built, simulator, ctx = _station_context("true")
    simulator.AdvanceTo(0.2)
    station = built.station
    sctx = station.GetMyContextFromRoot(ctx)
    q_meas = station.GetOutputPort("joint_position_measured").Eval(sctx)
    res = 2 * np.pi / 2 ** 15
    np.testing.assert_allclose(q_meas / res, np.round(q_meas / res),
                               atol=1e-9)
    plant = built.info.plant
    pctx = plant.GetMyContextFromRoot(ctx)
    q_true = plant.GetPositions(pctx)[built.info.joint_map.q_index]
    # One sample (2 ms) old and quantized: within motion + half a count.
    assert np.max(np.abs(q_meas - q_true)) < 0.01
    quat = station.GetOutputPort("imu_orientation").Eval(sctx)
    true_quat = plant.GetPositions(pctx)[:4]
    angle = 2 * np.arccos(min(1.0, abs(float(quat @ true_quat))))
    assert np.linalg.norm(quat) == pytest.approx(1.0)
    assert angle < 5 * 0.0087 * np.sqrt(3)   # within 5 sigma of the noise
    assert angle > 0.0                       # ...and the noise is on


def _attitude_error_rms(scale):
    """RMS angle (rad) between the station's AHRS attitude and the true
    pelvis attitude over the first 0.05 s, one sample per 2 ms (before
    the 5 mm drop lands: later the noise has moved the robot differently
    at each scale)."""
    built, simulator, ctx = _station_context(
        "true", 3, [f"sensors.noise_scale={scale}"])
    station, plant = built.station, built.info.plant
    sctx = station.GetMyContextFromRoot(ctx)
    pctx = plant.GetMyContextFromRoot(ctx)
    errs = []
    for k in range(1, 26):
        simulator.AdvanceTo(0.002 * k + 1e-4)
        quat = station.GetOutputPort("imu_orientation").Eval(sctx)
        true_quat = plant.GetPositions(pctx)[:4]
        errs.append(2 * np.arccos(min(1.0, abs(float(quat @ true_quat)))))
    return float(np.sqrt(np.mean(np.square(errs))))


def test_noise_scale_multiplies_the_sensor_noise():
    """sensors.noise_scale multiplies the noise: the same seed's AHRS
    attitude error is 4 times larger at 2 than at 0.5, and about sqrt(3)
    times the per-axis RMS at scale 1 (25 samples); a negative scale
    names the key."""
    lo, one, hi = (_attitude_error_rms(s) for s in (0.5, 1.0, 2.0))
    assert hi / lo == pytest.approx(4.0, rel=1e-6)
    assert one == pytest.approx(0.0087 * np.sqrt(3), rel=0.3)
    with pytest.raises(ThorInputError, match="sensors.noise_scale"):
        load_scenario(STAND, overrides=["sensors.noise_scale=-1"])


def test_sensor_noise_is_seeded_and_switchable():
    outs = []
    for noise, seed in (("true", 7), ("true", 7), ("false", 7), ("true", 8)):
        built, simulator, ctx = _station_context(noise, seed)
        simulator.AdvanceTo(0.05)
        sctx = built.station.GetMyContextFromRoot(ctx)
        outs.append(built.station.GetOutputPort(
            "foot_wrench_left").Eval(sctx).copy())
    np.testing.assert_array_equal(outs[0], outs[1])
    assert not np.allclose(outs[0], outs[2])
    assert not np.allclose(outs[0], outs[3])
    # The noise is about the configured 1 N / 0.1 N m per axis.
    assert np.max(np.abs(outs[0] - outs[2])) < 5.0


def test_ideal_actuation_is_the_impedance_law_clamped_and_rejects_nan():
    """tau = K (q_d - q) + B (v_d - v) + tau_ff (eq. 2.20), clamped at the
    effort limit; a NaN setpoint is held at the last torque and counted."""
    scenario = load_scenario(STAND)
    station, info = make_station(scenario)
    with quiet_drake_warnings():
        ctx = station.CreateDefaultContext()
    plant = info.plant
    pctx = plant.GetMyContextFromRoot(ctx)
    model.set_standing_state(plant, pctx, model_instance=info.robot_instance)
    q = plant.GetPositions(pctx)[info.joint_map.q_index]
    rng = np.random.default_rng(0)
    qd = q + rng.normal(0, 0.05, 30)
    ff = rng.normal(0, 5, 30)
    ff[3] = 1e4  # far above the knee's limit
    k, b = np.full(30, 100.0), np.full(30, 1.0)
    for name, value in (("joint_position_desired", qd),
                        ("joint_velocity_desired", np.zeros(30)),
                        ("joint_torque_feedforward", ff),
                        ("joint_stiffness", k), ("joint_damping", b)):
        station.GetInputPort(name).FixValue(ctx, value)
    imp = info.impedance
    ictx = imp.GetMyContextFromRoot(ctx)
    events = imp.EvalUniquePeriodicDiscreteUpdate(ictx)
    tau = events.get_vector(0).CopyToVector()
    expected = np.clip(k * (qd - q) + ff, -info.joint_map.effort,
                       info.joint_map.effort)
    np.testing.assert_allclose(tau, expected, rtol=1e-12, atol=1e-9)
    assert tau[3] == info.joint_map.effort[3]
    # NaN feedforward on one joint: held at the previous torque, counted.
    ictx.SetDiscreteState(0, tau)
    bad = ff.copy()
    bad[5] = np.nan
    station.GetInputPort("joint_torque_feedforward").FixValue(ctx, bad)
    events = imp.EvalUniquePeriodicDiscreteUpdate(ictx)
    tau2 = events.get_vector(0).CopyToVector()
    assert np.all(np.isfinite(tau2))
    assert tau2[5] == tau[5]
    assert events.get_vector(1).CopyToVector()[0] == 1


def _sole_height_after_settling(terrain):
    scenario = load_scenario(STAND, overrides=[f"terrain=!{terrain} {{}}"])
    result = run(scenario=scenario, duration=2.0)
    assert not result.metrics["fell"]
    plant = result.built.info.plant
    pctx = plant.GetMyContextFromRoot(result.context)
    return np.mean([plant.GetFrameByName(f"{s}_sole_frame").CalcPoseInWorld(
        pctx).translation()[2] for s in "lr"]), result


def test_grass_sinks_more_than_cement_under_the_standing_robot():
    """The defining property of the compliant terrain, on THOR itself."""
    z_cement, _ = _sole_height_after_settling("Cement")
    z_grass, result = _sole_height_after_settling("Grass")
    sink_cement, sink_grass = -z_cement, -z_grass
    assert sink_grass > 0.005
    assert sink_grass > 5 * max(sink_cement, 1e-6)
    m = result.metrics
    assert m["contact_force_z_over_weight"] == pytest.approx(1.0, abs=0.02)


SEA_STAND = STAND.parent / "stand_sea.yaml"


@pytest.mark.slow
def test_sea_stand_holds_the_weight_through_the_force_loop():
    """actuation: !SeaActuation: the same setpoint ports drive the legs
    through bus, joint impedance, force loop and SEAs; THOR stands, and the
    load-cell torque estimates agree with the true SEA torques."""
    result = run(scenario=load_scenario(SEA_STAND), duration=1.5)
    m = result.metrics
    assert not m["fell"]
    assert m["contact_force_z_over_weight"] == pytest.approx(1.0, abs=0.02)
    info = result.built.info
    chain = info.sea_chain
    ctx = result.context
    est = chain.estimator.GetOutputPort("joint_torque_estimated").Eval(
        chain.estimator.GetMyContextFromRoot(ctx))
    true = chain.bank.GetOutputPort("joint_torque").Eval(
        chain.bank.GetMyContextFromRoot(ctx))
    # Load-cell noise (2 N) and ADC steps through moment arms < 0.1 m.
    np.testing.assert_allclose(est, true, atol=2.0)
    station_ctx = result.built.station.GetMyContextFromRoot(ctx)
    reported = result.built.station.GetOutputPort(
        "joint_torque_estimated").Eval(station_ctx)[:12]
    np.testing.assert_allclose(reported, est, atol=5.0)


def test_sea_scenario_must_step_the_plant_at_the_force_loop_rate():
    from thor_drake.errors import ThorInputError

    with pytest.raises(ThorInputError, match="plant.time_step must equal"):
        load_scenario(SEA_STAND, overrides=["plant.time_step=0.001"])
    with pytest.raises(ThorInputError, match="rates must be equal"):
        load_scenario(SEA_STAND, overrides=[
            "actuation.impedance.rate_hz=1000.0"])


def test_sea_station_rejects_nan_setpoints_before_the_actuators():
    """A NaN setpoint frame never reaches the SEAs: the bus drops it (held
    last frame) and counts it."""
    scenario = load_scenario(SEA_STAND)
    built = build_diagram(scenario)
    with quiet_drake_warnings():
        simulator = Simulator(built.diagram)
    ctx = simulator.get_mutable_context()
    set_initial_conditions(built, ctx)
    station = built.station
    sctx = station.GetMyContextFromRoot(ctx)
    bad = np.zeros(30)
    bad[3] = np.nan
    station.GetInputPort("joint_torque_feedforward").FixValue(sctx, bad)
    simulator.AdvanceTo(0.02)
    assert station.GetOutputPort("rejected_setpoints").Eval(sctx)[0] >= 9
    chain = built.info.sea_chain
    f = chain.impedance.GetOutputPort("force_desired").Eval(
        chain.impedance.GetMyContextFromRoot(ctx))
    assert np.all(np.isfinite(f))
