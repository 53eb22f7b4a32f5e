"""Plans the walking controller was not tuned on: seeded random plans inside
the envelope and a one-step plan, with walk_cement.yaml's controller block
unchanged (tests/test_walk.py has the cement walk itself)."""

from pathlib import Path

import pytest

from thor_drake.cli import main
from thor_drake.run import run
from thor_drake.scenario import load_scenario
from walk_checks import check_walk

ROOT = Path(__file__).resolve().parent.parent
WALK = ROOT / "diagrams" / "walk_cement.yaml"


@pytest.mark.slow
@pytest.mark.parametrize("seed", [11, 12, 13])
def test_random_plans_walk(seed, tmp_path):
    """Seeded random plans inside the envelope, with walk_cement's
    controller block unchanged."""
    plan = tmp_path / f"plan{seed}.yaml"
    assert main(["plan", "random", "--seed", str(seed), "--steps", "4",
                 "--out", str(plan)]) == 0
    s = load_scenario(WALK, overrides=[f"controller.behavior.plan={plan}"])
    m = run(scenario=s, duration=1.0 + 4 * 3.6 + 2.0).metrics
    check_walk(m)


@pytest.mark.slow
def test_one_step_plan_walks(tmp_path):
    plan = tmp_path / "one.yaml"
    plan.write_text(
        "initial:\n  left_foot: [0.0, 0.095, 0.0, 0.0]\n"
        "  right_foot: [0.0, -0.095, 0.0, 0.0]\n"
        "com_height_m: 0.80\nsingle_support_com_height_m: 0.80\n"
        "final_double_support_s: 1.5\n"
        "steps:\n  - {foot: right, pose: [0.15, -0.095, 0.0, 0.0], "
        "duration_s: 3.0, double_support_s: 1.1, swing_apex_m: 0.08}\n")
    s = load_scenario(WALK, overrides=[f"controller.behavior.plan={plan}"])
    m = run(scenario=s, duration=6.5).metrics
    check_walk(m, final_tol=0.05)
    assert m["steps_planned"] == 1
