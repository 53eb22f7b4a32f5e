"""A plate and a pit the plan does not know, under walk_cement.yaml's
controller (docs/walking.md)."""

from pathlib import Path

import pytest

from thor_drake.run import run
from thor_drake.scenario import load_scenario

ROOT = Path(__file__).resolve().parent.parent
WALK = ROOT / "diagrams" / "walk_cement.yaml"


PLATE_PIT_PLAN = """\
initial:
  left_foot: [0.0, 0.095, 0.0, 0.0]
  right_foot: [0.0, -0.095, 0.0, 0.0]
com_height_m: 0.80
single_support_com_height_m: 0.80
final_double_support_s: 1.3125
steps:
"""
_STEP = ("  - {{foot: {foot}, pose: [{x}, {y}, 0.0, 0.0], duration_s: 3.5, "
         "double_support_s: 1.3125, swing_apex_m: 0.09}}\n")


@pytest.mark.slow
def test_plate_and_pit_absent_from_the_plan(tmp_path):
    """A 3 cm plate under the second foothold and a 3 cm pit under the
    third, neither in the plan (which puts every foothold at z = 0): the
    foot lands on the plate early and in the pit late, each step ends at
    the real contact (detected within 60 ms of it, never before), the
    schedule of the following steps shifts by the difference, and the walk
    goes on to its final stance."""
    feet = [("left", 0.175, 0.095), ("right", 0.35, -0.095),
            ("left", 0.525, 0.095), ("right", 0.70, -0.095),
            ("left", 0.875, 0.095), ("right", 0.875, -0.095)]
    plan = tmp_path / "plate_pit.yaml"
    plan.write_text(PLATE_PIT_PLAN + "".join(
        _STEP.format(foot=f, x=x, y=y) for f, x, y in feet))
    # Each 0.35 x 0.18 m, centred under its sole (the sole centre is
    # 3.5 cm ahead of the foothold): 5 cm of margin fore and aft, 2 cm
    # each side, and every other sole of the plan stays clear of both
    # (a sole half over the pit's rim tips into it, as it should).
    terrain = ("terrain=!Cement {features: ["
               "!Plate {center_xy: [0.385, -0.095], size_xy: [0.35, 0.18], "
               "height: 0.03}, "
               "!Pit {center_xy: [0.56, 0.095], size_xy: [0.35, 0.18], "
               "depth: 0.03}]}")
    s = load_scenario(WALK, overrides=[
        f"controller.behavior.plan={plan}", terrain])
    m = run(scenario=s, duration=1.0 + 6 * 3.5 + 2.0).metrics
    assert not m["fell"], m["fell_reason"]
    assert m["steps_completed"] == 6, m["steps"]
    assert m["walk_mode_final"] == "final"
    assert m["touchdowns_before_contact"] == 0
    assert m["touchdown_latency_ms_max"] <= 60.0
    plate, pit = m["steps"][1], m["steps"][2]
    assert plate["kind"] == "early" and pit["kind"] == "late"
    # The plate is met before the planned touchdown, the pit floor after.
    assert plate["touchdown_s"] < plate["planned_touchdown_s"] - 0.05
    assert pit["touchdown_s"] > pit["planned_touchdown_s"] + 0.05
    # Each landing is where the sole really is: on the plate, in the pit.
    assert plate["foothold"][2] == pytest.approx(0.03, abs=0.005)
    assert pit["foothold"][2] == pytest.approx(-0.03, abs=0.005)
    # The schedule: an early touchdown lengthens the coming double
    # support, so the next step keeps its planned time (3.5 s after the
    # plate step's planned touchdown); a late one shifts the next step,
    # timed from the real touchdown.
    assert pit["planned_touchdown_s"] == pytest.approx(
        plate["planned_touchdown_s"] + 3.5, abs=0.02)
    assert m["steps"][3]["planned_touchdown_s"] == pytest.approx(
        pit["touchdown_s"] + 3.5, abs=0.02)
    assert m["final_position_error_m"] < 0.05
