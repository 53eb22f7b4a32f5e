"""Faults that reach the controller, fault counters, the push application
point and the actuator limits (speed, continuous rating)."""

from pathlib import Path

import numpy as np
import pytest

from thor_drake.errors import ThorInputError
from thor_drake.estimation import state_estimator as est_mod
from thor_drake.scenario import load_scenario

DIAGRAMS = Path(__file__).resolve().parent.parent / "diagrams"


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
            f"controller.estimator.{key}={value}"])
        build_diagram(s)


@pytest.mark.parametrize("t", [0.1, 0.2, 0.5, 0.7, 1.0])
def test_nan_estimate_counted_as_fallback_and_robot_stands(t):
    """stand_double with a NaN estimate at t: the WBC's fallback count
    (qp_failures, STATUS_BAD_STATE) goes up by one, no setpoint is
    rejected and THOR keeps standing."""
    from thor_drake.run import run

    s = load_scenario(DIAGRAMS / "stand_double.yaml", overrides=[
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
        "actuation.bus.drop_probability=0.1"])
    m = run(scenario=s, duration=0.3).metrics
    assert m["bus_frames_dropped"] >= 3
    assert m["rejected_setpoints"] == 0
    assert not m["fell"]
    m = run(scenario=load_scenario(DIAGRAMS / "stand_double_sea.yaml"),
            duration=0.05).metrics
    assert m["bus_frames_dropped"] == 0
    m = run(scenario=load_scenario(DIAGRAMS / "stand_double.yaml"),
            duration=0.05).metrics
    assert m["bus_frames_dropped"] == 0 and m["rejected_setpoints"] == 0
