"""Reactive toe-off (Sec. 3.5.2, Fig. 4.9): the whole-body QP's per-foot
heel contact states and foot hold, the step behaviour's soft-limit
trigger, and the 0.35 m stride walk of diagrams/toe_off.yaml."""

import math
from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from thor_drake import conventions as cv
from thor_drake import model
from thor_drake.control import step as step_mod
from thor_drake.control import tasks
from thor_drake.control import wbc as mut
from thor_drake.control.stand import (StandBehavior, StandConfig,
                                      initial_foot_poses)
from thor_drake.errors import ThorInputError
from thor_drake.planning.footsteps import FootstepPlan

ROOT = Path(__file__).resolve().parent.parent
SCENARIO = ROOT / "diagrams" / "toe_off.yaml"
PLAN = ROOT / "diagrams" / "plans" / "toe_off.yaml"
CEMENT = ROOT / "diagrams" / "walk_cement.yaml"
PERIOD = 1.0 / 150.0


@pytest.fixture(scope="module")
def core():
    return mut.WbcCore(mut.WbcConfig())


@pytest.fixture(scope="module")
def stand(core):
    """(state, stand references) of the nominal double stance."""
    q_nom = model.nominal_joint_positions()
    feet, R = initial_foot_poses(core.cm, q_nom)
    beh = StandBehavior(config=StandConfig(), foot_poses=feet, pelvis_R=R,
                        q_reference=q_nom)
    return core.cm.default_state(q_nom), beh.references(0.0)


def _with(refs, **kw):
    import dataclasses

    return dataclasses.replace(refs, **kw)


# -- the whole-body QP ---------------------------------------------------
def test_default_heel_state_is_the_plain_path(core, stand):
    """heel_contacts None and (ON, ON) give the same tick, bit for bit."""
    x, refs = stand
    I0 = np.zeros(mut.WbcCore.N_INTEGRALS)
    tau0 = np.zeros(cv.NUM_CONTROLLED)
    a = core.tick(x, refs, I0, tau0)
    b = core.tick(x, _with(refs, heel_contacts=(tasks.HEEL_ON,
                                                tasks.HEEL_ON),
                           foot_hold=(False, False)), I0, tau0)
    assert a.status == b.status == mut.STATUS_OK
    assert np.array_equal(a.tau, b.tau) and np.array_equal(a.f, b.f)
    assert core.heel_layout(refs) == (None, None)


def test_heel_points_move_to_the_toe_line(core, stand):
    """HEEL_AT_TOE (right foot): its two heel points move onto the toe
    line, which is narrowed to +-``toe_line_half_width_m``; each heel
    point takes its toe point's position and Jacobian rows, those match
    the plant's Jacobian at the new points; the left foot is unchanged."""
    from pydrake.multibody.tree import JacobianWrtVariable

    x, refs = stand
    cm = core.cm
    plain = cm.terms(x)
    offs, off = core.heel_layout(_with(refs, heel_contacts=(
        tasks.HEEL_ON, tasks.HEEL_AT_TOE)))
    assert off is None
    moved = cm.terms(x, offs)
    np.testing.assert_array_equal(moved.p_corners[0:4],
                                  plain.p_corners[0:4])
    np.testing.assert_allclose(moved.p_corners[4:6], moved.p_corners[6:8],
                               atol=1e-12)
    np.testing.assert_allclose(moved.Jc[12:18], moved.Jc[18:24],
                               atol=1e-12)
    R, p = moved.X_foot[1]
    local = (moved.p_corners[4:8] - p) @ R          # sole frame
    hw = core.cfg.toe_line_half_width_m
    np.testing.assert_allclose(local[:, 0], cm.corners[0, 2], atol=1e-12)
    np.testing.assert_allclose(np.abs(local[:, 1]), hw, atol=1e-12)
    assert local[0, 1] < 0 < local[1, 1]
    # The rows are the plant's translational Jacobian at the new points.
    ctx = cm.plant.CreateDefaultContext()
    cm.plant.SetPositionsAndVelocities(ctx, x)
    pts = offs[1][:, 0:4]
    J = cm.plant.CalcJacobianTranslationalVelocity(
        ctx, JacobianWrtVariable.kV, cm.sole_body[1], pts,
        cm.plant.world_frame(), cm.plant.world_frame())
    np.testing.assert_allclose(moved.Jc[12:24], J, atol=1e-10)
    # The heel points really moved: 0.23 m along the sole (inset).
    d = np.linalg.norm(moved.p_corners[4] - plain.p_corners[4])
    assert d > 0.25 - 2 * core.cfg.contact_inset_m


def test_heel_off_foot_carries_load_on_its_toe_line_only(core, stand):
    """HEEL_OFF (left foot): its heel points get no force; the foot's
    optimized CoP lies on the toe line."""
    x, refs = stand
    r = core.tick(x, _with(refs, heel_contacts=(tasks.HEEL_OFF,
                                                tasks.HEEL_ON)),
                  np.zeros(mut.WbcCore.N_INTEGRALS),
                  np.zeros(cv.NUM_CONTROLLED))
    assert r.status == mut.STATUS_OK
    f = r.f
    assert np.all(np.abs(f[0:2]) < 1e-9)
    fz_left = f[2:4, 2].sum()
    assert fz_left > 50.0                 # the toe still carries load
    toe_x = core.cm.corners[0, 2]
    terms = core.cm.terms(x)
    R, p = terms.X_foot[0]
    cop = (f[2:4, 2] @ terms.p_corners[2:4]) / fz_left
    x_sole = R.T @ (cop - p)
    assert x_sole[0] == pytest.approx(toe_x, abs=1e-6)
    # Upper bounds: the left heel points pinned to zero.
    up = core.contact_upper(_with(refs, heel_contacts=(tasks.HEEL_OFF,
                                                       tasks.HEEL_ON)))
    assert np.all(up[0:2] == 0.0) and np.all(up[2:8] > 0.0)


def test_foot_hold_adds_the_angular_rows(core, stand):
    """foot_hold on a foot in contact adds its 3 angular task rows."""
    x, refs = stand
    terms = core.cm.terms(x)
    I0 = np.zeros(mut.WbcCore.N_INTEGRALS)
    n0 = sum(len(r[1]) for r in core.task_rows(terms, refs, I0)[0])
    held = _with(refs, foot_hold=(False, True))
    rows = core.task_rows(terms, held, I0)[0]
    assert sum(len(r[1]) for r in rows) == n0 + 3
    J = rows[-1][0]
    np.testing.assert_array_equal(J, terms.J_foot[1][0:3])


def test_bad_toe_line_width_names_the_key():
    with pytest.raises(ThorInputError, match="toe_line_half_width_m"):
        mut.validate_config(mut.WbcConfig(toe_line_half_width_m=0.0))


def test_bad_heel_state_is_rejected(core, stand):
    with pytest.raises(ValueError, match="heel_contacts"):
        core.heel_layout(_with(stand[1], heel_contacts=(0, 7)))


# -- the step behaviour's trigger -----------------------------------------
@pytest.fixture(scope="module")
def behavior(core):
    cfg = step_mod.Walk(plan=str(PLAN))
    q = model.nominal_joint_positions()
    beh = step_mod.StepBehavior(config=cfg, plan=FootstepPlan.load(PLAN),
                                controller_model=core.cm, q_reference=q,
                                period=PERIOD)
    return beh, core.cm.default_state(q)


def _double(beh, x, t=2.0):
    """A WalkState in double support of step 1 (right foot trailing)."""
    st = step_mod.WalkState([beh.plan.initial_left_foot,
                             beh.plan.initial_right_foot])
    ctx = beh.CreateDefaultContext()
    beh.GetInputPort("state_estimated").FixValue(ctx, x)
    st.mode = "double"
    st.step = 1
    beh._replan(st, t, x)
    return st


def _bend(cm, x, joint, value):
    x = x.copy()
    x[cm.qi[cv.index_of(joint)]] = value
    return x


def test_trigger_fires_on_the_soft_limits_only(behavior, core):
    """At the nominal stance nothing fires; the trailing (right) knee at
    its soft limit starts a toe-off (heel points to the toe line), the
    heel points go off ``toe_off_shift_s`` later; the ankle fires alone
    too; the leading leg's joints never do."""
    beh, x = behavior
    cfg = beh._cfg
    cm = core.cm
    st = _double(beh, x)
    k = cv.FEET.index(st.sub.steps[0].foot)
    assert k == 1
    beh._toe_off(st, 2.0, x, k)
    assert st.toe == step_mod.TOE_NONE
    # The leading (left) knee straight: still nothing.
    beh._toe_off(st, 2.0, _bend(cm, x, "l_knee_pitch", 0.1), k)
    assert st.toe == step_mod.TOE_NONE
    # Just above the soft limit: nothing; at it: the toe-off starts.
    lim = cfg.toe_off_knee_soft_limit_rad
    beh._toe_off(st, 2.0, _bend(cm, x, "r_knee_pitch", lim + 1e-3), k)
    assert st.toe == step_mod.TOE_NONE
    beh._toe_off(st, 2.0, _bend(cm, x, "r_knee_pitch", lim), k)
    assert st.toe == step_mod.TOE_SHIFTED
    assert st.toe_log["trigger"] == "knee_pitch"
    assert st.toe_log["time_s"] == 2.0
    refs = beh._references(st, 2.0)
    assert refs.heel_contacts == (tasks.HEEL_ON, tasks.HEEL_AT_TOE)
    assert refs.foot_hold is None
    # Heel off after the shift time, then the pivot reference.
    beh._toe_off(st, 2.0 + PERIOD, x, k)
    assert st.toe == step_mod.TOE_SHIFTED
    beh._toe_off(st, 2.0 + 2 * PERIOD, x, k)
    assert st.toe == step_mod.TOE_PIVOT
    t = 2.0 + cfg.toe_off_shift_s + cfg.toe_off_pivot_s
    refs = beh._references(st, t)
    assert refs.heel_contacts == (tasks.HEEL_ON, tasks.HEEL_OFF)
    assert refs.foot_hold == (False, True)
    R = refs.foot_R[1]
    assert step_mod._pitch_of(R) == pytest.approx(
        cfg.toe_off_max_pitch_rad)
    # The estimator no longer uses the pivoting foot as an anchor.
    ctx = beh.CreateDefaultContext()
    ctx.SetTime(t)
    ctx.get_mutable_abstract_state(0).set_value(st)
    w = beh.GetOutputPort("support_state").Eval(ctx)
    assert w[1] == 0.0 and w[0] == 1.0
    # The ankle soft limit fires on its own.
    st2 = _double(beh, x)
    beh._toe_off(st2, 2.0, _bend(
        cm, x, "r_ankle_pitch", cfg.toe_off_ankle_soft_limit_rad), k)
    assert st2.toe == step_mod.TOE_SHIFTED
    assert st2.toe_log["trigger"] == "ankle_pitch"


def test_swing_after_toe_off_starts_from_the_pivoted_foot(behavior, core):
    """Lift-off after a toe-off: the swing starts at the sole's estimated
    position, its pitch reference continues the pivot's (no jump) and
    is level again by ``toe_off_level_fraction`` of the swing."""
    beh, x = behavior
    cfg = beh._cfg
    st = _double(beh, x)
    k = 1
    st.toe, st.toe_t = step_mod.TOE_PIVOT, 2.0
    st.toe_log = {"lift_off_pitch_rad": None}
    t = 2.2
    pitch_ref = step_mod._pitch_of(beh._references(st, t).foot_R[k])
    assert pitch_ref > 0.05
    beh._lift_off(st, t, x)
    assert st.mode == "single" and st.toe == step_mod.TOE_NONE
    _, p = beh._sole_pose(x, k)
    np.testing.assert_allclose(st.swing.p0, p)
    refs = beh._references(st, t)
    assert step_mod._pitch_of(refs.foot_R[k]) == pytest.approx(pitch_ref)
    sw = st.swing
    t_level = sw.t0 + cfg.toe_off_level_fraction * (sw.t1 - sw.t0)
    peak = step_mod._pitch_of(beh._references(st, sw.t0 + (
        cfg.toe_off_swing_peak_fraction * (sw.t1 - sw.t0))).foot_R[k])
    assert peak == pytest.approx(cfg.toe_off_max_pitch_rad)
    assert abs(step_mod._pitch_of(beh._references(
        st, t_level + 1e-6).foot_R[k])) < 1e-9
    # A swing without a toe-off keeps the level, planned start.
    st3 = _double(beh, x)
    beh._lift_off(st3, t, x)
    np.testing.assert_allclose(st3.swing.p0, st3.feet[k][0:3])
    assert step_mod._pitch_of(beh._references(st3, t + 0.1).foot_R[k]) \
        == 0.0


@pytest.mark.parametrize("key,value", [
    ("toe_off_max_pitch_rad", 0.0), ("toe_off_pivot_s", 0.0),
    ("toe_off_shift_s", -0.1), ("toe_off_knee_soft_limit_rad", math.nan),
    ("toe_off_level_fraction", 0.2)])
def test_bad_toe_off_settings_name_the_key(key, value):
    with pytest.raises(ThorInputError, match=key):
        step_mod.validate_walk(step_mod.Walk(plan=str(PLAN),
                                             **{key: value}))


# -- the walks -------------------------------------------------------------
def _trailing_gaps(plan):
    """Per step: how far (m, along the leading foot's heading) the
    trailing foot is behind the leading one at the start of its double
    support, from the plan's footholds."""
    feet = [np.asarray(plan.initial_left_foot, float),
            np.asarray(plan.initial_right_foot, float)]
    out = []
    for s in plan.steps:
        k = cv.FEET.index(s.foot)
        lead = feet[1 - k]
        head = np.array([math.cos(lead[3]), math.sin(lead[3])])
        out.append(float(head @ (lead[0:2] - feet[k][0:2])))
        feet[k] = np.asarray(s.pose, float)
    return out


@pytest.fixture(scope="module")
def toe_walk():
    from thor_drake.run import run
    from thor_drake.scenario import load_scenario

    return run(scenario=load_scenario(SCENARIO)).metrics


@pytest.mark.slow
def test_toe_off_walk(toe_walk):
    """diagrams/toe_off.yaml (0.35 m stride, 1.5 s steps, Fig. 4.9):
    every step without a fall, the pelvis within 5 cm of the final
    stance, a toe-off on every step whose trailing foot starts its double
    support at least 0.3 m behind, and no leg joint within 3 deg of a
    hard limit."""
    m = toe_walk
    assert not m["fell"], m["fell_reason"]
    assert m["steps_completed"] == m["steps_planned"] == 5, m["steps"]
    assert m["walk_mode_final"] == "final"
    assert m["qp_failures"] == 0
    assert m["final_position_error_m"] < 0.05
    gaps = _trailing_gaps(FootstepPlan.load(PLAN))
    need = [i for i, g in enumerate(gaps) if g >= 0.3]
    assert len(need) >= 3
    for i in need:
        e = m["steps"][i]
        assert e["toe_off"] is not None, (i, e)
        assert e["toe_off"]["time_s"] < e["lift_off_s"]
    assert m["toe_offs"] == sum(1 for e in m["steps"] if e["toe_off"])
    assert m["leg_joint_limit_margin_min_deg"] > 3.0, \
        m["leg_joint_limit_margin_joint"]


@pytest.mark.slow
def test_hardware_gait_does_not_toe_off():
    """The 0.175 m hardware gait (walk_cement.yaml): its first three
    double supports (two of them with the trailing foot 0.175 m behind)
    log no toe-off."""
    from thor_drake.run import run
    from thor_drake.scenario import load_scenario

    m = run(scenario=load_scenario(CEMENT), duration=9.2).metrics
    assert not m["fell"]
    assert m["steps_completed"] >= 2
    assert m["toe_offs"] == 0
    assert all(e["toe_off"] is None for e in m["steps"])


def test_leg_joint_limit_margin_metric():
    """The smallest distance of a leg joint from its limit, over samples
    and both limits, in degrees; arm joints are not counted."""
    from thor_drake.control.walk_metrics import leg_joint_limit_margin

    jm = model.JointMap(
        names=("l_knee_pitch", "r_ankle_pitch", "l_shoulder_pitch"),
        q_index=np.array([0, 1, 2]), v_index=np.array([0, 1, 2]),
        actuator_index=np.array([0, 1, 2]),
        lower=np.array([0.0, -1.0, -3.0]), upper=np.array([2.0, 0.5, 3.0]),
        effort=np.ones(3))
    state = np.array([[1.0, 0.1, 1.5],       # knee: 0.1 from its lower
                      [0.0, 0.45, -0.9],     # ankle: 0.05 from its upper
                      [2.99, 0.0, 0.0],      # arm: ignored
                      [9.0, 9.0, 9.0]])      # a velocity row
    d, name = leg_joint_limit_margin(jm, state)
    assert name == "r_ankle_pitch"
    assert d == pytest.approx(math.degrees(0.05))
    assert leg_joint_limit_margin(jm, state[:, :0]) == (None, None)


def test_controller_block_is_walk_cements_but_the_plan():
    from thor_drake.scenario import load_scenario

    a = load_scenario(SCENARIO).controller
    b = load_scenario(CEMENT).controller
    assert Path(a.behavior.plan) == PLAN
    import dataclasses

    b = dataclasses.replace(b, behavior=dataclasses.replace(
        b.behavior, plan=a.behavior.plan))
    assert a == b
