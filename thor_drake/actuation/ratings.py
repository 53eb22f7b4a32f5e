"""How long each leg actuator works above its continuous force rating.

The THOR SEA delivers 2225 N peak and 640 N continuously (Table 2.2); the
model clamps only at the peak (the current limit, and the QP's actuator
force limit), so a run can ask more than the continuous rating for as long
as it likes -- single support asks ~1080 N of the stance hip-pitch
actuator.  :class:`ActuatorRatingMonitor` measures it: every ``period`` it
adds ``period`` to the time of each actuator whose |force| exceeds the
rating, and keeps each actuator's peak |force|.

Actuator forces: the SEA bank's spring forces (``actuation: !SeaActuation``)
or, with ideal joint torques, f = J^-T tau through the leg mechanisms
(eq. 2.9, :meth:`LegActuation.forces_from_torques`).
"""

import numpy as np
from pydrake.systems.framework import LeafSystem

from thor_drake.actuation.mechanisms import ACTUATOR_CONTINUOUS_FORCE_N

NUM_LEG_ACTUATORS = 12


class ActuatorRatingMonitor(LeafSystem):
    """Time above the continuous rating and peak |force| per actuator.

    .. pydrake_system::

        name: ActuatorRatingMonitor
        input_ports:
        - actuator_force   (12, N; without ``geometry``)
        - joint_torque     (12, N m; with ``geometry``: leg joints)
        - joint_position   (12, rad; with ``geometry``)
        output_ports:
        - actuator_over_rating_s  (12, s)
        - actuator_force_peak_n   (12, N)

    Args:
        period: sampling period (s); the force counts as held over it.
        rating_n: continuous force rating (N), Table 2.2.
        geometry: a LegActuation; given, the forces are J^-T tau.
    """

    def __init__(self, *, period: float,
                 rating_n: float = ACTUATOR_CONTINUOUS_FORCE_N,
                 geometry=None):
        super().__init__()
        n = NUM_LEG_ACTUATORS
        self._period = float(period)
        self._rating = float(rating_n)
        self._geometry = geometry
        if geometry is None:
            self._force = self.DeclareVectorInputPort("actuator_force", n)
        else:
            self._tau = self.DeclareVectorInputPort("joint_torque", n)
            self._q = self.DeclareVectorInputPort("joint_position", n)
        self._time = self.DeclareDiscreteState(n)
        self._peak = self.DeclareDiscreteState(n)
        self.DeclarePeriodicDiscreteUpdateEvent(self._period, 0.0,
                                                self._update)
        self.DeclareStateOutputPort("actuator_over_rating_s", self._time)
        self.DeclareStateOutputPort("actuator_force_peak_n", self._peak)

    def forces(self, context) -> np.ndarray:
        """The actuator forces (N) at ``context``."""
        if self._geometry is None:
            return np.asarray(self._force.Eval(context))
        return self._geometry.forces_from_torques(
            np.asarray(self._q.Eval(context)),
            np.asarray(self._tau.Eval(context)))

    def _update(self, context, ds):
        f = np.abs(self.forces(context))
        f = np.where(np.isfinite(f), f, 0.0)
        t = context.get_discrete_state(self._time).get_value()
        peak = context.get_discrete_state(self._peak).get_value()
        ds.set_value(self._time, t + self._period * (f > self._rating))
        ds.set_value(self._peak, np.maximum(peak, f))


def rating_metrics(built, root_context) -> dict:
    """``actuator_over_rating_s`` (actuator name -> s above 640 N),
    ``actuator_over_rating_max_s`` and ``actuator_force_peak_n`` (actuator
    name -> peak |force|, N) over the whole run; {} if the station has no
    monitor."""
    from thor_drake.actuation.mechanisms import make_leg_actuation

    station = built.station
    if not station.HasOutputPort("actuator_over_rating_s"):
        return {}
    ctx = station.GetMyContextFromRoot(root_context)
    names = make_leg_actuation().actuator_names
    over = station.GetOutputPort("actuator_over_rating_s").Eval(ctx)
    peak = station.GetOutputPort("actuator_force_peak_n").Eval(ctx)
    return {
        "actuator_over_rating_s": {n: float(x) for n, x in zip(names, over)},
        "actuator_over_rating_max_s": float(np.max(over)),
        "actuator_force_peak_n": {n: float(x) for n, x in zip(names, peak)},
    }
