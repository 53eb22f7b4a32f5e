"""The step behaviour (control/step.py) on its own: the Fig. 3.4 state
machine driven by fixed estimator and F/T inputs."""

from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from thor_drake import model
from thor_drake.control import step as mut
from thor_drake.control.wbc import ControllerModel
from thor_drake.errors import ThorInputError
from thor_drake.planning.footsteps import FootstepPlan

ROOT = Path(__file__).resolve().parent.parent
PLAN = ROOT / "diagrams" / "plans" / "walk_cement.yaml"
PERIOD = 1.0 / 150.0


@pytest.fixture(scope="module")
def cm():
    return ControllerModel()


def _two_steps():
    plan = FootstepPlan.load(PLAN)
    import dataclasses

    return dataclasses.replace(plan, steps=plan.steps[:2])


def _behavior(cm, plan=None, **kw):
    cfg = mut.Walk(plan=str(PLAN), **kw)
    q = model.nominal_joint_positions()
    beh = mut.StepBehavior(config=cfg, plan=plan or _two_steps(),
                           controller_model=cm, q_reference=q,
                           period=PERIOD)
    ctx = beh.CreateDefaultContext()
    beh.GetInputPort("state_estimated").FixValue(ctx, cm.default_state(q))
    return beh, ctx


def _load(beh, ctx, left, right):
    for name, fz in (("foot_wrench_left", left),
                     ("foot_wrench_right", right)):
        beh.GetInputPort(name).FixValue(
            ctx, np.array([0.0, -0.035 * fz, 0.0, 0.0, 0.0, fz]))


def test_state_machine_walks_two_steps_with_early_touchdowns(cm):
    """standing -> double -> single (the swing foot unloaded, its swing
    reference lifted) -> touchdown as soon as the swing sole reports load
    after half the swing (early: the schedule shifts) -> ... -> final."""
    beh, ctx = _behavior(cm)
    sim = Simulator(beh, ctx)
    _load(beh, ctx, 300.0, 300.0)
    sim.AdvanceTo(0.5)
    assert beh._get(ctx).mode == "standing"
    sim.AdvanceTo(1.1)
    st = beh._get(ctx)
    assert st.mode == "double" and st.replans == 1
    s0 = st.sub.steps[0]
    t_lift = st.t0 + s0.start_s + s0.double_support_s
    # Unloading ramp: the swing (left) weight falls to 0 at lift-off.
    w = beh.GetOutputPort("support_state").Eval(ctx)
    assert w[0] == pytest.approx(1.0)
    sim.AdvanceTo(t_lift - 0.5 * beh._cfg.unload_s)
    w = beh.GetOutputPort("support_state").Eval(ctx)
    assert 0.3 < w[0] < 0.7
    # Lift-off: the left sole in the air (-7 N: its own weight).
    _load(beh, ctx, -7.0, 590.0)
    sim.AdvanceTo(t_lift + 0.05)
    st = beh._get(ctx)
    assert st.mode == "single" and st.swing_foot == 0
    w = beh.GetOutputPort("support_state").Eval(ctx)
    np.testing.assert_array_equal(w, [0.0, 1.0])
    t_mid = 0.5 * (st.swing.t0 + st.swing.t1)
    sim.AdvanceTo(t_mid)
    refs = beh.GetOutputPort("task_references").Eval(ctx)
    assert refs.foot_p[0][2] == pytest.approx(0.09, abs=1e-3)
    # Load on the swing sole at 60% of the swing: an early touchdown.
    planned = st.swing.t1
    t_hit = st.swing.t0 + 0.6 * (st.swing.t1 - st.swing.t0)
    sim.AdvanceTo(t_hit)
    _load(beh, ctx, 100.0, 490.0)
    sim.AdvanceTo(t_hit + 4 * PERIOD)
    st = beh._get(ctx)
    assert st.mode == "double" and st.step == 1 and st.replans == 2
    e = st.log[0]
    assert e["kind"] == "early" and e["touchdown_s"] < planned - 0.5
    # Detected within the glitch filter (2 ticks) plus one tick.
    assert e["touchdown_s"] - t_hit <= 3 * PERIOD + 1e-9
    # The schedule shifted: step 1 starts at the touchdown.
    assert st.t0 == pytest.approx(e["touchdown_s"])
    # The landed foot's weight ramps up from near zero.
    w = beh.GetOutputPort("support_state").Eval(ctx)
    assert 0.0 < w[0] < 1.0 and w[1] == 1.0


def test_late_touchdown_goes_to_safe_stand(cm):
    """No load on the swing sole: the reference descends to the late limit,
    then the behaviour reports a late step and holds on the stance foot."""
    beh, ctx = _behavior(cm)
    sim = Simulator(beh, ctx)
    _load(beh, ctx, -7.0, 590.0)
    sim.AdvanceTo(1.05)
    st = beh._get(ctx)
    s0 = st.sub.steps[0]
    sim.AdvanceTo(st.t0 + s0.start_s + s0.duration_s + 0.1)
    st = beh._get(ctx)
    assert st.mode == "single"
    refs = beh.GetOutputPort("task_references").Eval(ctx)
    assert refs.foot_p[0][2] < -0.01          # still descending
    sim.AdvanceTo(st.swing.t_limit + 2 * PERIOD)
    st = beh._get(ctx)
    assert st.mode == "safe"
    assert st.log[-1]["kind"] == "late" and st.log[-1]["touchdown_s"] is None
    assert "no touchdown" in st.events[-1][1]
    # The DCM moves over the stance (right) sole, the left stays lifted.
    sim.AdvanceTo(st.hold[1] + 0.1)
    dcm = beh.GetOutputPort("dcm_reference").Eval(ctx)
    right = st.feet[1]
    assert abs(dcm[1] - right[1]) < 0.01
    w = beh.GetOutputPort("support_state").Eval(ctx)
    np.testing.assert_array_equal(w, [0.0, 1.0])


def test_plan_far_from_the_start_stance_is_rejected(cm):
    import dataclasses

    plan = _two_steps()
    far = dataclasses.replace(plan, initial_left_foot=np.array(
        [0.0, 0.2, 0.0, 0.0]))
    with pytest.raises(ThorInputError, match="plan_match_tolerance_m"):
        _behavior(cm, plan=far)


def test_walk_config_errors_name_the_key():
    with pytest.raises(ThorInputError, match="controller.behavior.plan"):
        mut.validate_walk(mut.Walk())
    with pytest.raises(ThorInputError,
                       match="controller.behavior.touchdown_force_high_n"):
        mut.validate_walk(mut.Walk(plan=str(PLAN),
                                   touchdown_force_high_n=1.0))
    with pytest.raises(ThorInputError, match="x.yaml"):
        mut.validate_walk(mut.Walk(plan="x.yaml"))


def test_sub_plan_keeps_remaining_steps_and_gaps():
    plan = FootstepPlan.load(PLAN)
    feet = [np.array([0.17, 0.1, 0.0, 0.0]), np.array([0.0, -0.1, 0.0, 0.0])]
    sub = mut.sub_plan(plan, 1, feet)
    assert len(sub.steps) == len(plan.steps) - 1
    assert sub.steps[0].start_s == 0.0
    assert sub.duration_s == pytest.approx(plan.duration_s
                                           - plan.steps[0].duration_s)
    np.testing.assert_array_equal(sub.initial_left_foot, feet[0])
    two = mut.sub_plan(plan, 1, feet, count=2)
    assert len(two.steps) == 2
    assert two.final_double_support_s == plan.steps[3].double_support_s


def test_sub_plan_extends_the_first_double_support():
    """An early touchdown's replan: the first double support (and step)
    grows by ``extend_s`` and every later step starts that much later, so
    the next lift-off keeps its planned time."""
    plan = FootstepPlan.load(PLAN)
    feet = [np.array([0.17, 0.1, 0.0, 0.0]), np.array([0.0, -0.1, 0.0, 0.0])]
    base = mut.sub_plan(plan, 1, feet)
    ext = mut.sub_plan(plan, 1, feet, extend_s=0.12)
    s0, e0 = base.steps[0], ext.steps[0]
    assert e0.double_support_s == pytest.approx(s0.double_support_s + 0.12)
    assert e0.duration_s == pytest.approx(s0.duration_s + 0.12)
    assert e0.start_s == 0.0
    for a, b in zip(base.steps[1:], ext.steps[1:]):
        assert b.start_s == pytest.approx(a.start_s + 0.12)
        assert b.duration_s == a.duration_s
    assert ext.duration_s == pytest.approx(base.duration_s + 0.12)
    # A late touchdown (negative earliness) changes nothing.
    late = mut.sub_plan(plan, 1, feet, extend_s=-0.05)
    assert late.steps == base.steps


def test_touchdown_replan_starts_the_ecmp_at_the_stance_toe():
    """The DCM plan made at a touchdown continues the single support's
    eCMP (the stance sole's toe point): from the DCM the full plan has at
    that touchdown, its VRP over the MPC window stays on the stance sole
    (within 2 cm of the full plan's), where the same replan from the new
    stance's centre pushes it more than 5 cm off (past the sole's outer
    edge)."""
    from thor_drake.planning import dcm
    from thor_drake.planning.footsteps import foot_point

    plan = FootstepPlan.load(PLAN)
    cfg = dcm.DcmPlannerConfig()
    full = dcm.plan_dcm(plan, cfg)
    s1 = plan.steps[1]
    k = int(round(s1.start_s / full.dt))
    feet = [plan.steps[0].pose, plan.initial_right_foot]
    sub = mut.sub_plan(plan, 1, feet)
    toe = foot_point(plan.initial_right_foot, cfg.toe_off_offset_m)
    n = int(round(0.5 / full.dt))
    dev = {}
    for name, e0 in (("toe", toe), ("centre", None)):
        tr = dcm.plan_dcm(sub, cfg, initial_dcm=full.dcm[k],
                          initial_ecmp=e0)
        dev[name] = np.max(np.linalg.norm(
            tr.vrp[:n, :2] - full.vrp[k:k + n, :2], axis=1))
    assert dev["toe"] < 0.02
    assert dev["centre"] > 0.05


def _swing_with_noisy_sole(cm, sd_n, *, load_n=0.0, seed=0, **kw):
    """The left swing of the two-step plan with the swing sole's F/T
    reading -7 N (its weight) plus ``load_n`` plus white noise of
    ``sd_n`` (normal force and, in proportion, the torques), drawn anew
    every tick.  Returns the behaviour's state at the planned touchdown
    (or at the first touchdown before it)."""
    beh, ctx = _behavior(cm, **kw)
    sim = Simulator(beh, ctx)
    _load(beh, ctx, 300.0, 300.0)
    sim.AdvanceTo(1.1)
    st = beh._get(ctx)
    s0 = st.sub.steps[0]
    t_lift = st.t0 + s0.start_s + s0.double_support_s
    sim.AdvanceTo(t_lift - PERIOD / 2)
    rng = np.random.default_rng(seed)
    t = sim.get_context().get_time()
    while True:
        st = beh._get(ctx)
        if st.mode == "single" and t > 0.5 * (st.swing.t0 + st.swing.t1):
            fz = -7.0 + load_n
        else:
            fz = -7.0
        n = rng.standard_normal(6) * sd_n * np.array(
            [0.1, 0.1, 0.1, 0.0, 0.0, 1.0])
        wl = np.array([0.0, -0.035 * fz, 0.0, 0.0, 0.0, fz]) + n
        beh.GetInputPort("foot_wrench_left").FixValue(ctx, wl)
        beh.GetInputPort("foot_wrench_right").FixValue(
            ctx, np.array([0.0, -0.035 * 590.0, 0.0, 0.0, 0.0, 590.0]))
        t += PERIOD
        sim.AdvanceTo(t)
        st = beh._get(ctx)
        if st.step > 0 or (st.mode == "single" and t > st.swing.t1):
            return st


def test_touchdown_threshold_follows_the_sensor_noise(cm):
    """8 N of F/T noise in the air: the fixed 8 N threshold fires in
    mid-swing, the noise-scaled one (4 x the measured 8 N) does not, and
    still sees a real 60 N landing; at 1 N of noise the threshold stays
    at 8 N, so a 12 N load counts."""
    fixed = _swing_with_noisy_sole(cm, 8.0, touchdown_noise_factor=0.0)
    assert fixed.step == 1 and fixed.log[0]["kind"] == "early"
    quiet = _swing_with_noisy_sole(cm, 8.0)
    assert quiet.step == 0 and quiet.mode == "single"
    assert quiet.noise_sd == pytest.approx(8.0, rel=0.2)
    landed = _swing_with_noisy_sole(cm, 8.0, load_n=60.0)
    assert landed.step == 1 and landed.log[0]["kind"] == "early"
    small = _swing_with_noisy_sole(cm, 1.0, load_n=12.0)
    assert small.step == 1


def test_white_noise_sd_ignores_slow_motion_and_spikes():
    """The in-air estimate: white noise of 2 N on a 6 N, 2 Hz swing of
    the sole's inertial load (sampled at 150 Hz) and two 80 N spikes reads
    about 2 N, where the plain standard deviation reads over 4 N."""
    rng = np.random.default_rng(3)
    t = np.arange(160) * PERIOD
    fz = -7.0 + 6.0 * np.sin(2 * np.pi * 2.0 * t) + rng.normal(0, 2.0, 160)
    fz[[40, 90]] += 80.0
    assert np.std(fz) > 4.0
    assert mut.white_noise_sd(fz) == pytest.approx(2.0, rel=0.2)
    assert mut.white_noise_sd(fz[:mut.MIN_NOISE_SAMPLES - 1]) is None


def test_touchdown_noise_factor_is_validated():
    with pytest.raises(ThorInputError, match="touchdown_noise_factor"):
        mut.validate_walk(mut.Walk(plan=str(PLAN),
                                   touchdown_noise_factor=-1.0))
