"""The CAN bus: one-frame latency, frame loss holds the last setpoint."""

import numpy as np
import pytest
from pydrake.common import RandomDistribution, RandomGenerator
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource, LogVectorOutput, RandomSource)

from thor_drake.actuation import bus as mut
from thor_drake.errors import ThorInputError


class Ramp(__import__("pydrake.systems.framework",
                      fromlist=["LeafSystem"]).LeafSystem):
    """Outputs the time (a signal whose every sample is distinct)."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("y", 2, lambda c, o: o.SetFromVector(
            [c.get_time(), -c.get_time()]))


def _run(drop_probability, seed=0, duration=1.0):
    b = DiagramBuilder()
    ramp = b.AddSystem(Ramp())
    bus = b.AddSystem(mut.CanBus(signals=[("setpoint", 2, 0.0)],
                                 config=mut.CanBusConfig(
                                     drop_probability=drop_probability)))
    b.Connect(ramp.get_output_port(), bus.GetInputPort("setpoint"))
    if drop_probability > 0:
        u = b.AddSystem(RandomSource(RandomDistribution.kUniform, 1, 0.002))
        b.Connect(u.get_output_port(), bus.GetInputPort("uniform_sample"))
    else:
        b.Connect(b.AddSystem(ConstantVectorSource([1.0])).get_output_port(),
                  bus.GetInputPort("uniform_sample"))
    log = LogVectorOutput(bus.GetOutputPort("setpoint"), b, 0.002)
    d = b.Build()
    sim = Simulator(d)
    d.SetRandomContext(sim.get_mutable_context(), RandomGenerator(seed))
    sim.AdvanceTo(duration)
    ctx = sim.get_context()
    dropped = bus.GetOutputPort("frames_dropped").Eval(
        bus.GetMyContextFromRoot(ctx))[0]
    data = log.FindLog(ctx)
    return data.sample_times(), data.data(), dropped


def test_one_frame_latency():
    """The value delivered at tick k was sampled at tick k-1 (2 ms)."""
    t, y, dropped = _run(0.0)
    late = t > 0.01
    # A consumer at tick k (here the logger, which like every discrete
    # system at that instant sees the state before the tick's updates)
    # reads the frame sampled at tick k-1: y(t) = t - 2 ms.
    np.testing.assert_allclose(y[0, late], t[late] - 0.002, atol=1e-12)
    assert dropped == 0


def test_dropped_frames_hold_the_last_setpoint_and_are_seeded():
    t, y, dropped = _run(0.2, seed=3)
    assert 0.1 * 500 < dropped < 0.3 * 500
    steps = np.diff(y[0])
    # Lost frames: the value holds (zero step) and never runs ahead.
    assert np.sum(steps == 0) >= dropped - 2
    late = t > 0.01
    assert np.all(y[0, late] <= t[late] - 0.002 + 1e-12)
    assert _run(0.2, seed=3)[2] == dropped
    assert _run(0.2, seed=4)[2] != dropped


@pytest.mark.parametrize("kwargs, message", [
    (dict(rate_hz=0.0), "rate_hz must be positive"),
    (dict(drop_probability=1.0), r"drop_probability must be in \[0, 1\)"),
])
def test_bad_config(kwargs, message):
    with pytest.raises(ThorInputError, match=message):
        mut.CanBus(signals=[("x", 1, 0.0)],
                   config=mut.CanBusConfig(**kwargs))
