"""DcmPlanner and DcmTracker LeafSystems: ports, replanning, and the closed
loop around a point-mass plant."""

from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (BasicVector, DiagramBuilder,
                                       LeafSystem)
from pydrake.systems.primitives import ConstantVectorSource

import thor_drake.planning.dcm as dcm
import thor_drake.planning.dcm_systems as mut
from thor_drake.planning.footsteps import FootstepPlan

PLANS = Path(__file__).resolve().parents[1] / "diagrams" / "plans"


@pytest.fixture(scope="module")
def plan():
    return FootstepPlan.load(PLANS / "flat_4_steps.yaml")


def test_port_names_and_sizes(plan):
    planner = mut.DcmPlanner(plan=plan)
    tracker = mut.DcmTracker()
    assert {planner.get_input_port(i).get_name(): planner.get_input_port(
        i).size() for i in range(planner.num_input_ports())} == {
            "dcm_estimated": 3}
    assert {planner.get_output_port(i).get_name(): planner.get_output_port(
        i).size() for i in range(planner.num_output_ports())} == {
            "dcm_reference": 6, "vrp_reference": 3, "ecmp_reference": 3,
            "omega": 2}
    assert {tracker.get_input_port(i).get_name(): tracker.get_input_port(
        i).size() for i in range(tracker.num_input_ports())} == {
            "com_state_estimated": 6, "dcm_reference": 6, "omega": 2,
            "angular_momentum_estimated": 3}
    assert tracker.GetOutputPort("momentum_rate_desired").size() == 6
    assert tracker.config.period_s == pytest.approx(1.0 / 150.0)
    # No direct feedthrough: the planner's outputs depend on time and state.
    assert not planner.HasAnyDirectFeedthrough()
    assert not tracker.HasAnyDirectFeedthrough()


def test_planner_outputs_match_plan_and_replans_from_current_dcm(plan):
    """At t = 0 the outputs equal plan_dcm's; at each double-support onset
    the planner replans from the DCM on its input (MPC starts there)."""
    planner = mut.DcmPlanner(plan=plan)
    ctx = planner.CreateDefaultContext()
    xi_in = np.array([0.04, 0.01, 0.80])
    planner.get_input_port().FixValue(ctx, xi_in)
    sim = Simulator(planner, ctx)
    sim.Initialize()
    ref = dcm.plan_dcm(plan, initial_dcm=xi_in)
    out = planner.GetOutputPort("dcm_reference").Eval(ctx)
    np.testing.assert_allclose(out[:3], xi_in, atol=1e-12)
    np.testing.assert_allclose(out[3:], ref.dcm_dot[0], atol=1e-12)
    np.testing.assert_allclose(planner.GetOutputPort("omega").Eval(ctx),
                               [ref.omega[0], ref.omega_dot[0]])
    onsets = planner.replan_times
    np.testing.assert_allclose(onsets, [0.0, 0.8, 1.6, 2.4, 3.2])
    for k, t_on in enumerate(onsets[1:], start=1):
        sim.AdvanceTo(t_on + 1e-9)
        st = planner.get_plan_state(ctx)
        assert st.replans == k and st.next_replan == k + 1
        assert st.trajectory.t[0] == pytest.approx(t_on)
        np.testing.assert_allclose(st.trajectory.dcm[0], xi_in, atol=1e-12)
        np.testing.assert_allclose(
            planner.GetOutputPort("dcm_reference").Eval(ctx)[:3], xi_in,
            atol=1e-5)
    sim.AdvanceTo(plan.duration_s)
    assert planner.get_plan_state(ctx).replans == len(onsets) - 1


def test_tracker_output_matches_pure_functions():
    """One tick of the tracker equals eqs. 3.19/3.20 evaluated directly, and
    the integral advances by period * error."""
    cfg = dcm.DcmTrackerConfig(b_k=2.0)
    tracker = mut.DcmTracker(config=cfg)
    ctx = tracker.CreateDefaultContext()
    x = np.array([0.1, -0.05, 0.82, 0.2, 0.1, -0.03])
    ref = np.array([0.12, -0.02, 0.81, 0.3, 0.05, 0.0])
    w = np.array([3.5, 0.4])
    k = np.array([0.5, -1.0, 2.0])
    tracker.GetInputPort("com_state_estimated").FixValue(ctx, x)
    tracker.GetInputPort("dcm_reference").FixValue(ctx, ref)
    tracker.GetInputPort("omega").FixValue(ctx, w)
    tracker.GetInputPort("angular_momentum_estimated").FixValue(ctx, k)
    sim = Simulator(tracker, ctx)
    sim.AdvanceTo(0.5 * cfg.period_s)          # the tick at t = 0
    xi = x[:3] + x[3:] / w[0]
    r = dcm.vrp_command(xi, ref[:3], ref[3:], np.zeros(3), w[0], w[1],
                        cfg.k_xi, cfg.k_Xi)
    h = dcm.momentum_rate_desired(x[:3], r, w[0], w[1], cfg.mass_kg, k, 2.0)
    np.testing.assert_allclose(
        tracker.GetOutputPort("momentum_rate_desired").Eval(ctx), h)
    np.testing.assert_allclose(tracker.GetOutputPort("vrp_commanded").Eval(
        ctx), r)
    np.testing.assert_allclose(h[:3], -2.0 * k)
    np.testing.assert_allclose(ctx.get_discrete_state(0).get_value(),
                               cfg.period_s * (ref[:3] - xi))


class PointMass(LeafSystem):
    """m x_ddot = l_dot_desired + d (continuous), output [x; x_dot]."""

    def __init__(self, mass, bias):
        super().__init__()
        self._m, self._d = mass, np.asarray(bias, float)
        self.DeclareContinuousState(3, 3, 0)
        self._u = self.DeclareVectorInputPort("momentum_rate", 6)
        self.DeclareVectorOutputPort(
            "com_state", 6, self._calc,
            prerequisites_of_calc={self.all_state_ticket()})

    def _calc(self, context, out: BasicVector):
        out.SetFromVector(context.get_continuous_state_vector().CopyToVector())

    def DoCalcTimeDerivatives(self, context, derivatives):
        s = context.get_continuous_state_vector().CopyToVector()
        u = self._u.Eval(context)
        derivatives.get_mutable_vector().SetFromVector(
            np.concatenate([s[3:], (u[3:] + self._d) / self._m]))


class DcmOfCom(LeafSystem):
    """xi = x + x_dot / omega (eq. 4.6), for the planner's input."""

    def __init__(self):
        super().__init__()
        self._x = self.DeclareVectorInputPort("com_state", 6)
        self._w = self.DeclareVectorInputPort("omega", 2)
        self.DeclareVectorOutputPort("dcm", 3, self._calc)

    def _calc(self, context, out: BasicVector):
        x = self._x.Eval(context)
        out.SetFromVector(dcm.dcm_from_com(x[:3], x[3:], self._w.Eval(
            context)[0]))


def _closed_loop(plan, bias, x0_offset, tracker_config=None):
    b = DiagramBuilder()
    planner = b.AddSystem(mut.DcmPlanner(plan=plan))
    tracker = b.AddSystem(mut.DcmTracker(config=tracker_config))
    mass = tracker.config.mass_kg
    plant = b.AddSystem(PointMass(mass, bias))
    to_dcm = b.AddSystem(DcmOfCom())
    b.Connect(plant.get_output_port(), tracker.GetInputPort(
        "com_state_estimated"))
    b.Connect(planner.GetOutputPort("dcm_reference"),
              tracker.GetInputPort("dcm_reference"))
    b.Connect(planner.GetOutputPort("omega"), tracker.GetInputPort("omega"))
    b.Connect(tracker.GetOutputPort("momentum_rate_desired"),
              plant.get_input_port())
    b.Connect(plant.get_output_port(), to_dcm.GetInputPort("com_state"))
    b.Connect(planner.GetOutputPort("omega"), to_dcm.GetInputPort("omega"))
    b.Connect(to_dcm.get_output_port(), planner.get_input_port())
    diagram = b.Build()
    ctx = diagram.CreateDefaultContext()
    x0 = plan.initial_com_position() + x0_offset
    plant.GetMyContextFromRoot(ctx).SetContinuousState(
        np.concatenate([x0, np.zeros(3)]))
    sim = Simulator(diagram, ctx)
    sim.get_mutable_integrator().set_target_accuracy(1e-8)
    return diagram, planner, plant, to_dcm, sim


def _dcm_errors(planner, to_dcm, sim, times):
    ctx = sim.get_mutable_context()
    out = []
    for t in times:
        sim.AdvanceTo(t)
        ref = planner.GetOutputPort("dcm_reference").Eval(
            planner.GetMyContextFromRoot(ctx))
        xi = to_dcm.get_output_port().Eval(to_dcm.GetMyContextFromRoot(ctx))
        out.append(ref[:3] - xi)
    return np.array(out)


def test_closed_loop_tracks_plan_with_replanning(plan):
    """Planner + tracker + point mass, the CoM starting 1.4 cm off the
    nominal plan: the first plan and each replan start at the measured DCM
    (error ~0 right after every onset) and the tracker keeps the DCM within
    2.5 mm of the reference in between (150 Hz sampling error)."""
    diagram, planner, plant, to_dcm, sim = _closed_loop(
        plan, bias=np.zeros(3), x0_offset=[0.01, -0.01, 0.0])
    times = np.arange(0.05, plan.duration_s + 1e-9, 0.05)
    errs = np.linalg.norm(_dcm_errors(planner, to_dcm, sim, times), axis=1)
    ctx = planner.GetMyContextFromRoot(sim.get_context())
    assert planner.get_plan_state(ctx).replans == len(
        planner.replan_times) - 1
    assert errs.max() < 2.5e-3
    assert errs[-1] < 1e-3
    # Just after each onset the error is what one 5 ms check can add.
    sim2 = _closed_loop(plan, np.zeros(3), [0.01, -0.01, 0.0])
    after = planner.replan_times[1:] + 0.0051
    e_after = np.linalg.norm(_dcm_errors(sim2[1], sim2[3], sim2[4], after),
                             axis=1)
    assert e_after.max() < 1e-4


def _standing_loop(cfg, bias, T):
    """DcmTracker alone holding a constant DCM above the feet."""
    xi = np.array([0.035, 0.0, 0.8])
    w = np.sqrt(dcm.GRAVITY / xi[2])
    b = DiagramBuilder()
    tracker = b.AddSystem(mut.DcmTracker(config=cfg))
    plant = b.AddSystem(PointMass(cfg.mass_kg, bias))
    ref = b.AddSystem(ConstantVectorSource(np.concatenate([xi, np.zeros(3)])))
    om = b.AddSystem(ConstantVectorSource([w, 0.0]))
    b.Connect(plant.get_output_port(),
              tracker.GetInputPort("com_state_estimated"))
    b.Connect(ref.get_output_port(), tracker.GetInputPort("dcm_reference"))
    b.Connect(om.get_output_port(), tracker.GetInputPort("omega"))
    b.Connect(tracker.GetOutputPort("momentum_rate_desired"),
              plant.get_input_port())
    diagram = b.Build()
    ctx = diagram.CreateDefaultContext()
    plant.GetMyContextFromRoot(ctx).SetContinuousState(
        np.concatenate([xi, np.zeros(3)]))
    sim = Simulator(diagram, ctx)
    sim.AdvanceTo(T)
    s = plant.GetMyContextFromRoot(ctx).get_continuous_state_vector()
    s = s.CopyToVector()
    return xi - dcm.dcm_from_com(s[:3], s[3:], w), w


def test_tracker_integral_removes_force_bias_in_diagram():
    """A constant 30 N / -20 N horizontal force on the point mass: with the
    hardware gains the DCM error vanishes; with k_Xi = 0 it settles at
    -d / (m omega k_xi)."""
    bias = np.array([30.0, -20.0, 0.0])
    e, _ = _standing_loop(dcm.DcmTrackerConfig(), bias, 30.0)
    assert np.abs(e).max() < 1e-3
    e0, w = _standing_loop(dcm.DcmTrackerConfig(k_Xi=(0, 0, 0)), bias, 30.0)
    np.testing.assert_allclose(e0[:2], -bias[:2] / (60.0 * w * 2.5),
                               rtol=0.05)
