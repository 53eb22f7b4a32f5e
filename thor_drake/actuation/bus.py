"""The CAN bus between the high-level computer and the joint controllers.

THOR's motor controllers exchange setpoints and estimates with the field
computer over CANopen at 500 Hz with a synchronous read/write pattern
(Sec. 2.3.2).  :class:`CanBus` models one direction of that link:

- it samples its inputs every ``period`` (2 ms) into its discrete state;
  everything downstream sees that frame until the next tick, so a consumer
  ticking at the same instants reads the frame of the previous tick (a
  one-sample latency: Drake's discrete updates at one instant are
  simultaneous);
- optionally each frame is lost with probability ``drop_probability``; the
  receiver then keeps the last delivered frame (hold last setpoint);
- frames whose values are not finite are treated as corrupt and rejected
  the same way (the receiver keeps the last delivered frame).

The two are counted apart: ``frames_dropped`` counts the frames lost on the
link, ``frames_rejected`` the corrupt ones that arrived (a lost frame is
never inspected, so it is counted as lost only).

Randomness comes from the ``uniform_sample`` input (a Drake RandomSource
with a uniform distribution, seeded through the Context), so a run is
reproducible from its seed.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import LeafSystem

from thor_drake.errors import ThorInputError


@dataclass
class CanBusConfig:
    """The setpoint bus.

    Attributes:
        rate_hz: frame rate (500 Hz, Sec. 2.3.2).
        drop_probability: probability that a frame is lost (0 = lossless).
    """
    rate_hz: float = 500.0
    drop_probability: float = 0.0


def validate_bus(config: CanBusConfig) -> None:
    if not (np.isfinite(config.rate_hz) and config.rate_hz > 0):
        raise ThorInputError(
            f"bus.rate_hz must be positive, got {config.rate_hz}")
    if not 0.0 <= config.drop_probability < 1.0:
        raise ThorInputError("bus.drop_probability must be in [0, 1), got "
                             f"{config.drop_probability}")


class CanBus(LeafSystem):
    """One direction of the bus: named vector signals, delayed one frame.

    .. pydrake_system::

        name: CanBus
        input_ports:
        - <signal name> (one per signal)
        - uniform_sample (1, optional: needed when drop_probability > 0)
        output_ports:
        - <signal name> (one per signal, delayed one frame)
        - frames_dropped (1, count of frames lost on the link)
        - frames_rejected (1, count of non-finite frames rejected)

    Args:
        signals: list of (name, size, initial value) of the carried vectors.
        config: the bus config.
    """

    def __init__(self, *, signals, config: CanBusConfig):
        super().__init__()
        validate_bus(config)
        self._p_drop = config.drop_probability
        self._inputs, self._delivered = [], []
        for name, size, initial in signals:
            initial = np.broadcast_to(np.asarray(initial, float), (size,))
            self._inputs.append(self.DeclareVectorInputPort(name, size))
            self._delivered.append(self.DeclareDiscreteState(initial.copy()))
        self._uniform = self.DeclareVectorInputPort("uniform_sample", 1)
        self._dropped = self.DeclareDiscreteState(1)
        self._rejected = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / config.rate_hz, 0.0,
                                                self._update)
        for (name, _, _), idx in zip(signals, self._delivered):
            self.DeclareStateOutputPort(name, idx)
        self.DeclareStateOutputPort("frames_dropped", self._dropped)
        self.DeclareStateOutputPort("frames_rejected", self._rejected)

    def _update(self, context, ds):
        lost = False
        if self._p_drop > 0.0:
            lost = self._uniform.Eval(context)[0] < self._p_drop
        if lost:
            # The receiver keeps the last delivered frame.
            count = context.get_discrete_state(self._dropped).get_value()
            ds.set_value(self._dropped, count + 1)
            return
        frames = [port.Eval(context) for port in self._inputs]
        if not all(np.all(np.isfinite(f)) for f in frames):
            count = context.get_discrete_state(self._rejected).get_value()
            ds.set_value(self._rejected, count + 1)
        else:
            for frame, idx in zip(frames, self._delivered):
                ds.set_value(idx, frame)


def bus_metrics(built, root_context) -> dict:
    """``bus_frames_dropped``: setpoint frames lost on the bus over the run
    (the station output; 0 with ideal actuation); ``sensor_frames_dropped``:
    sensor frames lost (``sensors.dropout_probability``), summed over the
    four groups."""
    station = built.station
    ctx = station.GetMyContextFromRoot(root_context)
    return {"bus_frames_dropped": int(station.GetOutputPort(
        "bus_frames_dropped").Eval(ctx)[0]),
            "sensor_frames_dropped": int(station.GetOutputPort(
                "sensor_frames_dropped").Eval(ctx).sum())}
