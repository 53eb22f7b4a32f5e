"""Drake systems for the time-varying DCM planner and tracker.

Thin wrappers around :mod:`thor_drake.planning.dcm`: the math lives there.
"""

from __future__ import annotations

import copy

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from thor_drake.planning import dcm
from thor_drake.planning.footsteps import FootstepPlan


class _PlannerState:
    """Abstract state of :class:`DcmPlanner`: the current plan and the index
    of the next scheduled replan.  Treated as immutable (events install a
    new instance), so copies share the trajectory arrays."""

    def __init__(self, trajectory, next_replan: int, replans: int):
        self.trajectory = trajectory
        self.next_replan = next_replan
        self.replans = replans

    def __deepcopy__(self, memo):
        return copy.copy(self)


class DcmPlanner(LeafSystem):
    """Plans the time-varying DCM reference (Ch. 4) and replans it at the
    onset of each double support of the plan's schedule, from the current
    DCM (MPC over the first window, eqs. 4.18-4.19).  The plan is kept in
    abstract state; outputs interpolate it at the context time.

    .. pydrake_system::

        name: DcmPlanner
        input_ports:
        - dcm_estimated (optional)
        output_ports:
        - dcm_reference
        - vrp_reference
        - ecmp_reference
        - omega

    - ``dcm_estimated`` (3): current DCM xi = x + x_dot / omega (m).  Read
      only at initialization and at replans; unconnected, the planner uses
      the plan's initial CoM state and then its own reference (no jump).
    - ``dcm_reference`` (6): [xi_r; xi_dot_r] (m, m/s).
    - ``vrp_reference`` (3): r_vrp (m), eq. 4.11 (MPC output in the window).
    - ``ecmp_reference`` (3): r_ecmp (m), Sec. 4.5.1.
    - ``omega`` (2): [omega; omega_dot] (rad/s, rad/s^2).

    Args:
        plan: the footstep plan; its times are simulation times.
        config: planner settings.
        check_period_s: period of the replan check (s); default the plan's
            sample period.  Replans happen at the first check at or after
            each double-support onset (the plan starts at the onset time).
    """

    def __init__(self, *, plan: FootstepPlan,
                 config: dcm.DcmPlannerConfig | None = None,
                 check_period_s: float | None = None):
        super().__init__()
        self._plan = plan
        self._config = config or dcm.DcmPlannerConfig()
        self._onsets = plan.double_support_onsets()
        period = float(check_period_s or self._config.dt_s or plan.dt_s)
        self._tol = 0.5 * period
        self._dcm_in = self.DeclareVectorInputPort("dcm_estimated", 3)
        initial = dcm.plan_dcm(plan, self._config)
        self._state = self.DeclareAbstractState(
            AbstractValue.Make(_PlannerState(initial, 1, 0)))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0,
                                                    self._maybe_replan)
        deps = {self.time_ticket(), self.abstract_state_ticket(self._state)}
        self.DeclareVectorOutputPort(
            "dcm_reference", 6, self._calc_dcm, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort(
            "vrp_reference", 3, self._calc_vrp, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort(
            "ecmp_reference", 3, self._calc_ecmp, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort(
            "omega", 2, self._calc_omega, prerequisites_of_calc=deps)

    @property
    def replan_times(self) -> np.ndarray:
        """The scheduled replan times (double-support onsets, s)."""
        return self._onsets.copy()

    def get_plan_state(self, context) -> _PlannerState:
        """The abstract state (trajectory, next_replan, replans)."""
        return context.get_abstract_state(int(self._state)).get_value()

    def _current_dcm(self, context, fallback):
        if self._dcm_in.HasValue(context):
            return np.array(self._dcm_in.Eval(context))
        return fallback

    def _initialize(self, context, state):
        xi0 = self._current_dcm(context, None)
        traj = dcm.plan_dcm(self._plan, self._config, initial_dcm=xi0)
        state.get_mutable_abstract_state(int(self._state)).set_value(
            _PlannerState(traj, 1, 0))
        return EventStatus.Succeeded()

    def _maybe_replan(self, context, state):
        st = self.get_plan_state(context)
        t = context.get_time()
        k = st.next_replan
        if k >= len(self._onsets) or t < self._onsets[k] - self._tol:
            return EventStatus.DidNothing()
        t_s = float(self._onsets[k])
        ref = st.trajectory.sample(t_s)
        xi0 = self._current_dcm(context, ref["dcm"])
        traj = dcm.plan_dcm(self._plan, self._config, start_time=t_s,
                            initial_dcm=xi0, initial_com=ref["com"],
                            initial_com_velocity=ref["com_dot"])
        state.get_mutable_abstract_state(int(self._state)).set_value(
            _PlannerState(traj, k + 1, st.replans + 1))
        return EventStatus.Succeeded()

    def _sample(self, context):
        return self.get_plan_state(context).trajectory.sample(
            context.get_time())

    def _calc_dcm(self, context, output: BasicVector):
        s = self._sample(context)
        output.SetFromVector(np.concatenate([s["dcm"], s["dcm_dot"]]))

    def _calc_vrp(self, context, output: BasicVector):
        output.SetFromVector(self._sample(context)["vrp"])

    def _calc_ecmp(self, context, output: BasicVector):
        output.SetFromVector(self._sample(context)["ecmp"])

    def _calc_omega(self, context, output: BasicVector):
        s = self._sample(context)
        output.SetFromVector([s["omega"], s["omega_dot"]])


class DcmTracker(LeafSystem):
    """DCM tracking law (eq. 3.19) and momentum objective (eq. 3.20) at the
    whole-body controller rate, with the DCM error integral in discrete
    state.  Outputs are held between ticks (zero-order hold).

    .. pydrake_system::

        name: DcmTracker
        input_ports:
        - com_state_estimated
        - dcm_reference
        - omega
        - angular_momentum_estimated (optional)
        output_ports:
        - momentum_rate_desired
        - vrp_commanded

    - ``com_state_estimated`` (6): [x; x_dot] of the CoM (m, m/s); the DCM
      is xi = x + x_dot / omega (eq. 4.6) with the reference omega.
    - ``dcm_reference`` (6): [xi_r; xi_dot_r], e.g. from DcmPlanner.
    - ``omega`` (2): [omega; omega_dot], e.g. from DcmPlanner.
    - ``angular_momentum_estimated`` (3): centroidal angular momentum k
      (N m s); unconnected means k_dot_d = 0.
    - ``momentum_rate_desired`` (6): Drake order [k_dot_d; l_dot_d]:
      k_dot_d = -b_k k, l_dot_d = m (omega^2 - omega_dot)(x - r_vrp)
      (eq. 3.20), the total linear momentum rate (sum f_c - m g).
    - ``vrp_commanded`` (3): r_vrp of eq. 3.19 (m).

    Discrete state: group 0 the DCM error integral (3, m s), group 1 the
    held momentum rate (6), group 2 the held VRP (3).  At each tick the
    command uses the integral so far, then the integral advances by
    period * (xi_r - xi) (forward Euler).

    Args:
        config: gains, mass and period (default: hardware gains, 150 Hz).
    """

    def __init__(self, *, config: dcm.DcmTrackerConfig | None = None):
        super().__init__()
        self._cfg = config or dcm.DcmTrackerConfig()
        self._com = self.DeclareVectorInputPort("com_state_estimated", 6)
        self._ref = self.DeclareVectorInputPort("dcm_reference", 6)
        self._omega = self.DeclareVectorInputPort("omega", 2)
        self._k = self.DeclareVectorInputPort("angular_momentum_estimated",
                                              3)
        self._integral = self.DeclareDiscreteState(3)
        self._hdot = self.DeclareDiscreteState(6)
        self._vrp = self.DeclareDiscreteState(3)
        self.DeclarePeriodicDiscreteUpdateEvent(self._cfg.period_s, 0.0,
                                                self._update)
        self.DeclareStateOutputPort("momentum_rate_desired", self._hdot)
        self.DeclareStateOutputPort("vrp_commanded", self._vrp)

    @property
    def config(self) -> dcm.DcmTrackerConfig:
        return self._cfg

    def _update(self, context, discrete_state):
        c = self._cfg
        x = np.asarray(self._com.Eval(context))
        ref = np.asarray(self._ref.Eval(context))
        w, wd = self._omega.Eval(context)
        k = (np.asarray(self._k.Eval(context))
             if self._k.HasValue(context) else None)
        integ = context.get_discrete_state(self._integral).get_value()
        xi = dcm.dcm_from_com(x[:3], x[3:], w)
        r = dcm.vrp_command(xi, ref[:3], ref[3:], integ, w, wd, c.k_xi,
                            c.k_Xi)
        hdot = dcm.momentum_rate_desired(x[:3], r, w, wd, c.mass_kg,
                                         angular_momentum=k, b_k=c.b_k)
        discrete_state.get_mutable_vector(self._integral).SetFromVector(
            integ + c.period_s * (ref[:3] - xi))
        discrete_state.get_mutable_vector(self._hdot).SetFromVector(hdot)
        discrete_state.get_mutable_vector(self._vrp).SetFromVector(r)
        return EventStatus.Succeeded()
