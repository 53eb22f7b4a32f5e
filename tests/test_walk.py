"""Walking system tests: the step behaviour on the whole stack.

The acceptance figures of the walking scenarios (docs/walking.md):
every step walked without a fall, the pelvis within 5 cm of the final
stance, the DCM error (true DCM against the reference) below 2 cm RMS and
6 cm peak, touchdowns detected within 60 ms of the true contact and never
before it (tests/walk_checks.py).  Plans the controller was not tuned on
are in tests/test_walk_plans.py, the plate and pit in
tests/test_walk_plate_pit.py, the SEA walk in tests/test_walk_sea.py (one
file each, so that the suite's workers share them out).
"""

from pathlib import Path

import numpy as np
import pytest

from thor_drake.cli import main
from thor_drake.run import run
from thor_drake.scenario import load_scenario
from walk_checks import check_walk

ROOT = Path(__file__).resolve().parent.parent
WALK = ROOT / "diagrams" / "walk_cement.yaml"


@pytest.fixture(scope="module")
def cement_walk():
    return run(scenario=load_scenario(WALK)).metrics


@pytest.mark.slow
def test_walk_cement_walks_every_step(cement_walk):
    """walk_cement.yaml: the hardware gait, nine steps on cement."""
    m = cement_walk
    check_walk(m)
    assert m["steps_planned"] == 9
    assert m["distance_m"] == pytest.approx(1.4, abs=0.05)
    assert m["foothold_error_max_m"] < 0.02
    assert m["estimator_drift_m"] < 0.05
    assert m["cop_error_rms_m"] < 0.05
    assert m["late_touchdowns"] == 0
    # No leg joint within 3 deg of its hard stop (the closing swing's
    # lower apex, diagrams/plans/walk_cement.yaml).
    assert m["leg_joint_limit_margin_min_deg"] > 3.0


@pytest.fixture(scope="module")
def first_steps_adjustable():
    """12 s (three steps) of walk_cement.yaml with the step adjustment
    on."""
    s = load_scenario(WALK, overrides=[
        "controller.behavior.step_adjustment=true"])
    return run(scenario=s, duration=12.0).metrics


@pytest.mark.slow
def test_step_adjustment_leaves_the_unpushed_walk_alone(
        cement_walk, first_steps_adjustable):
    """With ``step_adjustment: true`` and no push the DCM never leaves the
    reference by the 3 cm threshold, so no foothold moves, no double
    support is cut, and the first three steps land when and where the
    walk without it lands them (12 s of the same scenario)."""
    m = first_steps_adjustable
    assert m["step_adjustments"] == 0
    assert not any("adjust" in e or "cut" in e for _, e in m["walk_events"])
    assert len(m["steps"]) == 3
    for a, b in zip(m["steps"], cement_walk["steps"]):
        assert a["adjusted_foothold"] is None and a["adjustments"] == []
        assert a["touchdown_s"] == b["touchdown_s"]
        assert a["foothold"] == pytest.approx(b["foothold"], abs=1e-9)


@pytest.mark.slow
def test_step_adjustment_moves_the_pushed_step_and_lands_it_there():
    """25 N s forward on the back at 45 % of step 2's swing (without the
    adjustment THOR falls from 16 N s there, docs/robustness.md): once the
    DCM has left the stance sole the adjustment moves that foothold
    forward and shortens the swing, the foot lands within 2 cm of the
    adjusted foothold, no later than the adjusted time, and THOR walks on
    through step 3."""
    s = load_scenario(WALK, overrides=[
        "controller.behavior.step_adjustment=true", "push.swing_step=2",
        "push.swing_fraction=0.45", "push.duration_s=0.1",
        "push.force_n=[250.0, 0.0, 0.0]", "metrics.stop_after_fall_s=0.5"])
    m = run(scenario=s, duration=15.0).metrics
    assert not m["fell"]
    assert m["steps"][3]["touchdown_s"] is not None
    e = m["steps"][2]
    assert m["step_adjustments"] >= 1
    moves = [a for a in e["adjustments"] if "failed" not in a]
    assert moves and moves[0]["foothold_move_m"][0] > 0.1
    assert moves[0]["swing_left_s"] < moves[0]["planned_swing_left_s"]
    planned = e["planned_touchdown_s"]
    assert e["touchdown_s"] is not None
    assert e["touchdown_s"] <= planned + 0.1
    assert e["touchdown_s"] < cement_walk_step_2_touchdown() - 0.5
    d = np.subtract(e["foothold"][0:2], e["adjusted_foothold"][0:2])
    assert float(np.linalg.norm(d)) < 0.02


@pytest.mark.slow
def test_replanning_every_tick_tracks_no_worse(first_steps_adjustable):
    """``replan: every_tick``: the DCM plan remade from the estimated DCM
    at every controller tick walks the same three steps with a DCM error
    (true DCM against the reference) no larger than the touchdown
    replans' (the run above, whose references are those of the plain
    walk), and its CoP error no larger either."""
    s = load_scenario(WALK, overrides=[
        "controller.behavior.replan=every_tick"])
    m = run(scenario=s, duration=12.0).metrics
    base = first_steps_adjustable
    assert not m["fell"] and m["steps_completed"] == 3
    assert m["qp_failures"] == 0
    assert m["dcm_error_rms_m"] <= base["dcm_error_rms_m"]
    assert m["dcm_error_max_m"] <= base["dcm_error_max_m"]
    assert m["cop_error_rms_m"] <= base["cop_error_rms_m"]
    assert m["behavior_update_ms_median"] is not None


def cement_walk_step_2_touchdown():
    """Step 2's planned touchdown in walk_cement.yaml's nominal schedule."""
    from thor_drake.control.step import load_walk_plan, planned_swing

    s = load_scenario(WALK)
    w = s.controller.behavior
    return planned_swing(w, load_walk_plan(w), 2)[1]


def test_rejected_plan_fails_before_the_simulation(tmp_path, capsys):
    """A plan the planner rejects (a step far beyond the leg's reach) is a
    one-line input error naming the plan, before any simulation."""
    bad = tmp_path / "far.yaml"
    bad.write_text(
        "initial:\n  left_foot: [0.0, 0.095, 0.0, 0.0]\n"
        "  right_foot: [0.0, -0.095, 0.0, 0.0]\n"
        "com_height_m: 0.80\nsingle_support_com_height_m: 0.80\n"
        "steps:\n  - {foot: left, pose: [2.0, 0.1, 0.0, 0.0], "
        "duration_s: 3.0, double_support_s: 1.0}\n")
    code = main(["run", str(WALK), "--set",
                 f"controller.behavior.plan={bad}", "--duration", "0"])
    assert code == 2
    err = capsys.readouterr().err
    assert "far.yaml" in err and "too long" in err


def test_walk_scenario_plan_path_is_relative_to_the_file():
    s = load_scenario(WALK)
    plan = Path(s.controller.behavior.plan)
    assert plan.is_absolute() and plan.exists()
    assert plan == (ROOT / "diagrams" / "plans" / "walk_cement.yaml")


def test_missing_plan_is_an_input_error(capsys):
    code = main(["run", str(WALK), "--set",
                 "controller.behavior.plan=nope.yaml", "--duration", "0"])
    assert code == 2
    assert "nope.yaml" in capsys.readouterr().err


def test_plan_random_cli(tmp_path, capsys):
    from thor_drake.planning.footsteps import FootstepPlan
    from thor_drake.planning.random_plans import ENVELOPE

    out = tmp_path / "p.yaml"
    assert main(["plan", "random", "--seed", "3", "--steps", "6", "--out",
                 str(out)]) == 0
    plan = FootstepPlan.load(out)
    assert len(plan.steps) == 6
    lo, hi = ENVELOPE["duration_s"]
    assert all(lo <= s.duration_s <= hi for s in plan.steps)
    # The same seed gives the same plan; another seed another.
    out2 = tmp_path / "q.yaml"
    main(["plan", "random", "--seed", "3", "--steps", "6", "--out",
          str(out2)])
    assert out.read_text() == out2.read_text()
    main(["plan", "random", "--seed", "4", "--steps", "6", "--out",
          str(out2)])
    assert out.read_text() != out2.read_text()
    assert main(["plan", "random", "--seed", "-1", "--steps", "3", "--out",
                 str(out2)]) == 2
    assert main(["plan", "random", "--seed", "1", "--steps", "0", "--out",
                 str(out2)]) == 2
    assert "--steps" in capsys.readouterr().err


@pytest.mark.slow
def test_walking_figures_example(tmp_path):
    """examples/walking_figures.py on a one-step plan (the left foot
    swings): the four figures are written, and their series are
    physical: the left sole carries nothing while it swings, and in the
    final stance each foot carries about half the weight, measured and
    optimized alike.  Fig. 2.17: in single support the stance hip roll
    torque is the gravity moment, about that joint's axis, of everything
    it holds up (a static oracle from the true state), far above the
    swing hip's; the applied torque follows the command; the hip yaw
    torque (a vertical axis: no gravity moment) stays an order of
    magnitude below the hip roll torque, as in the dissertation."""
    import importlib.util

    import numpy as np

    from thor_drake.control.walk_plots import walk_series

    plan = tmp_path / "one_left.yaml"
    plan.write_text(
        "initial:\n  left_foot: [0.0, 0.095, 0.0, 0.0]\n"
        "  right_foot: [0.0, -0.095, 0.0, 0.0]\n"
        "com_height_m: 0.80\nsingle_support_com_height_m: 0.80\n"
        "final_double_support_s: 1.5\n"
        "steps:\n  - {foot: left, pose: [0.15, 0.095, 0.0, 0.0], "
        "duration_s: 3.0, double_support_s: 1.1, swing_apex_m: 0.08}\n")
    spec = importlib.util.spec_from_file_location(
        "walking_figures", ROOT / "examples" / "walking_figures.py")
    ex = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ex)
    out = tmp_path / "figs"
    result = ex.run_result(out_dir=out, plan=plan, duration=7.0)
    m = result.metrics
    assert m["steps_completed"] == 1 and not m["fell"]
    for name in ("fig3_9_dcm.png", "fig3_10_left_foot_force.png",
                 "fig3_11_cop.png", "fig2_17_hip_torques.png",
                 "walk_metrics.json"):
        assert (out / name).stat().st_size > 1000, name
    # The series the figures were drawn from.
    series = walk_series(result)
    weight = 60.0 * 9.81
    ts = series["t_state"]
    e = m["steps"][0]
    swing = (ts > e["lift_off_s"] + 0.3) & (ts < e["touchdown_s"] - 0.3)
    assert np.abs(series["fz_left_measured"][swing]).max() < 10.0
    end = ts > ts[-1] - 0.5
    share = series["fz_left_measured"][end].mean() / weight
    assert 0.3 < share < 0.7
    t = series["t"]
    opt = series["fz_left_opt"][t > t[-1] - 0.5].mean() / weight
    assert abs(opt - share) < 0.05
    # Fig. 2.17 (rows l_hip_yaw, l_hip_roll, r_hip_yaw, r_hip_roll).
    applied = series["tau_hip_applied"]
    held = np.clip(np.searchsorted(t, ts, side="right") - 1, 0, len(t) - 1)
    commanded = series["tau_hip_commanded"][:, held]
    X = result.built.loggers["state"].FindLog(result.context).data()
    stance = applied[3, swing]
    oracle = np.array([_held_gravity_moment(result.built, "r_hip_roll", x)
                       for x in X[:, swing].T])
    assert np.all(np.abs(stance - oracle) < 0.1 * np.abs(oracle))
    assert np.abs(oracle).min() > 40.0
    assert np.abs(applied[1, swing]).max() < 0.2 * np.abs(stance).min()
    assert np.abs(applied[:, swing] - commanded[:, swing]).max() < (
        0.05 * np.abs(stance).min())
    roll_peak = np.abs(applied[[1, 3]]).max()
    assert np.abs(applied[[0, 2]]).max() < 0.1 * roll_peak
    assert np.abs(series["tau_hip_commanded"][[0, 2]]).max() < (
        0.1 * np.abs(series["tau_hip_commanded"][[1, 3]]).max())


def _held_gravity_moment(built, joint_name, x):
    """Gravity moment about a joint's axis of the robot's bodies on its
    parent side (N m, positive about the axis): the torque the joint
    carries statically when that side rests on it alone."""
    import numpy as np

    plant, robot = built.info.plant, built.info.robot_instance
    joint = plant.GetJointByName(joint_name, robot)
    child_side = set(plant.GetBodiesKinematicallyAffectedBy([joint.index()]))
    ctx = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(ctx, x)
    X_WJ = joint.frame_on_child().CalcPoseInWorld(ctx)
    axis_W = X_WJ.rotation() @ joint.revolute_axis()
    moment = np.zeros(3)
    for i in plant.GetBodyIndices(robot):
        body = plant.get_body(i)
        m = body.get_mass(ctx)
        if i in child_side or m == 0.0:
            continue
        p = body.EvalPoseInWorld(ctx) @ body.CalcCenterOfMassInBodyFrame(ctx)
        moment += np.cross(p - X_WJ.translation(), [0.0, 0.0, -9.81 * m])
    return float(axis_W @ moment)


def test_last_flight_end_ignores_chatter():
    """The true-contact reference of the touchdown latency: the end of the
    last flight of 50 ms or more, not a 10 ms gap of a chattering
    landing."""
    import numpy as np

    from thor_drake.control.walk_metrics import last_flight_end

    t = np.arange(0.0, 1.0, 0.001)
    air = (t > 0.1) & (t < 0.6)
    assert last_flight_end(t, air) == pytest.approx(0.599)
    chatter = air | ((t > 0.65) & (t < 0.66))
    assert last_flight_end(t, chatter) == pytest.approx(0.599)
    assert last_flight_end(t, np.zeros_like(t, bool)) == float("inf")


def test_loose_stones_follow_the_walking_plan():
    """``!LooseStones`` without ``footholds_xy`` on a walking scenario lies
    under the plan's footholds: one stone per foothold, each within the
    feature's ``spread`` of a sole centre the plan steps onto."""
    import numpy as np

    from thor_drake.builder import build_diagram
    from thor_drake.control.step import plan_sole_centers

    s = load_scenario(WALK, overrides=[
        "terrain=!Cement {features: [!LooseStones {per_foothold: 1}]}"])
    centers = np.array(plan_sole_centers(s.controller.behavior))
    assert centers.shape == (9, 2)
    # The plan's footholds are sole frames; the centres are 3.5 cm ahead.
    assert centers[0] == pytest.approx([0.175 + 0.035, 0.095])
    stones = build_diagram(s).info.terrain.free_pieces
    assert len(stones) == 9
    spread = s.terrain.features[0].spread
    for st in stones:
        d = np.linalg.norm(centers - st.X_WP.translation()[0:2], axis=1)
        assert d.min() <= spread + 1e-9


@pytest.mark.parametrize("name", ["walk_gravel", "walk_grass", "walk_debris"])
def test_terrain_walks_share_walk_cements_controller(name):
    """The terrain walks run the cement walk's plan with the same
    controller block (the controller knows nothing of the terrain) and
    the same plant settings; only the terrain differs."""
    cement = load_scenario(WALK)
    other = load_scenario(ROOT / "diagrams" / f"{name}.yaml")
    assert other.controller == cement.controller
    assert other.plant == cement.plant
    assert other.actuation == cement.actuation
    assert other.terrain != cement.terrain
