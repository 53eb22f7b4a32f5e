"""FootstepPlan loading and validation: every bad plan gets its error."""

import copy
from pathlib import Path

import numpy as np
import pytest
import yaml

import thor_drake.planning.footsteps as mut
from thor_drake.errors import ThorInputError

PLANS = Path(__file__).resolve().parents[1] / "diagrams" / "plans"

GOOD = {
    "initial": {"left_foot": [0.0, 0.1, 0.0, 0.0],
                "right_foot": [0.0, -0.1, 0.0, 0.0]},
    "com_height_m": 0.8,
    "single_support_com_height_m": 0.85,
    "dt_s": 0.005,
    "steps": [
        {"foot": "left", "pose": [0.25, 0.1, 0.0, 0.0], "duration_s": 1.0,
         "double_support_s": 0.33, "swing_apex_m": 0.09},
        {"foot": "right", "pose": [0.5, -0.1, 0.0, 0.0], "duration_s": 1.0,
         "double_support_s": 0.33, "swing_apex_m": 0.09},
    ],
}


def _write(tmp_path, data, name="plan.yaml"):
    p = tmp_path / name
    p.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    return p


def _mutated(fn):
    d = copy.deepcopy(GOOD)
    fn(d)
    return d


@pytest.mark.parametrize("name", sorted(p.name for p in PLANS.glob("*.yaml")))
def test_shipped_plans_load(name):
    """Every plan file in diagrams/plans is valid."""
    plan = mut.FootstepPlan.load(PLANS / name)
    assert plan.duration_s > 0 and plan.steps


def test_schedule_of_good_plan(tmp_path):
    """Phases alternate double/single support with the documented times;
    the final double support defaults to the last step's."""
    plan = mut.FootstepPlan.load(_write(tmp_path, GOOD))
    ph = plan.phases()
    assert [p.kind for p in ph] == ["double", "single"] * 2 + ["double"]
    assert [p.t_start for p in ph] == pytest.approx([0, .33, 1, 1.33, 2])
    assert ph[-1].t_end == pytest.approx(2.33)
    assert plan.duration_s == pytest.approx(2.33)
    assert ph[1].support == "right" and ph[3].support == "left"
    np.testing.assert_allclose(ph[3].left, [0.25, 0.1, 0, 0])
    np.testing.assert_allclose(plan.double_support_onsets(), [0, 1, 2])
    np.testing.assert_allclose(plan.initial_com_position(),
                               [mut.SOLE_CENTER_X_M, 0.0, 0.8])


def test_fig4_5_plan_matches_the_dissertation():
    """The Fig. 4.5 plan: 4 steps 0.07/0.14/0.21/0.28 m high, turning,
    1 s steps with 0.33 s double support, 0.85 m CoM height."""
    plan = mut.FootstepPlan.load(PLANS / "fig4_5_stairs.yaml")
    assert [s.pose[2] for s in plan.steps] == pytest.approx(
        [0.07, 0.14, 0.21, 0.28])
    yaws = [s.pose[3] for s in plan.steps]
    assert np.all(np.diff(yaws) > 0)
    assert all(s.duration_s == 1.0 and s.double_support_s == 0.33
               for s in plan.steps)
    assert plan.single_support_com_height_m == 0.85


def test_sole_overlap_geometry():
    """Soles are 0.25 x 0.14 m rectangles about the ankle (heel -0.09, toe
    +0.16, +-0.07): side by side 0.14 m apart touch but do not overlap."""
    a = np.array([0.0, 0.0, 0.0, 0.0])
    assert not mut.soles_overlap(a, [0.0, 0.14, 0.0, 0.0])
    assert mut.soles_overlap(a, [0.0, 0.139, 0.0, 0.0])
    assert not mut.soles_overlap(a, [0.25, 0.0, 0.0, 0.0])
    assert mut.soles_overlap(a, [0.249, 0.0, 0.0, 0.0])
    # Rotated 90 degrees: the heel (0.09 m behind the ankle) now points to
    # -y, so the heel edge is at y0 - 0.09 against the other's +0.07 edge.
    assert mut.soles_overlap(a, [0.0, 0.15, 0.0, np.pi / 2])
    assert not mut.soles_overlap(a, [0.0, 0.17, 0.0, np.pi / 2])
    corners = mut.sole_corners([1.0, 2.0, 0.0, 0.0])
    np.testing.assert_allclose(corners.min(0), [0.91, 1.93])
    np.testing.assert_allclose(corners.max(0), [1.16, 2.07])


BAD_PLANS = [
    ("negative duration", lambda d: d["steps"][0].update(duration_s=-1.0),
     r"steps\[0\]\.duration_s must be > 0"),
    ("zero double support",
     lambda d: d["steps"][1].update(double_support_s=0.0),
     r"steps\[1\]\.double_support_s must be > 0"),
    ("no single support",
     lambda d: d["steps"][0].update(double_support_s=1.0),
     r"steps\[0\]: double_support_s .* must be shorter"),
    ("zero final double support",
     lambda d: d.update(final_double_support_s=0),
     r"final_double_support_s must be > 0"),
    ("zero dt", lambda d: d.update(dt_s=0.0), r"dt_s must be > 0"),
    ("dt longer than a phase", lambda d: d.update(dt_s=0.5),
     r"dt_s = 0.5 s is longer than the shortest phase"),
    ("non-increasing times",
     lambda d: (d["steps"][0].update(start_s=1.0),
                d["steps"][1].update(start_s=1.0)),
     r"non-increasing times: steps\[1\]\.start_s"),
    ("overlapping step times",
     lambda d: d["steps"][1].update(start_s=0.5),
     r"steps\[1\]\.start_s = 0.5 s is before steps\[0\] ends at 1 s"),
    ("NaN pose", lambda d: d["steps"][1]["pose"].__setitem__(1, float("nan")),
     r"steps\[1\]\.pose\[1\] must be finite"),
    ("inf height", lambda d: d.update(com_height_m=float("inf")),
     r"com_height_m must be finite"),
    ("NaN duration", lambda d: d["steps"][0].update(duration_s=float("nan")),
     r"steps\[0\]\.duration_s must be finite"),
    ("step too long", lambda d: d["steps"][0].update(
        pose=[0.7, 0.1, 0.0, 0.0]),
     r"steps\[0\] is too long: .* 0.728 m .* the leg allows 0.6 m"),
    ("step too high", lambda d: d["steps"][1].update(
        pose=[0.5, -0.1, 0.35, 0.0]),
     r"steps\[1\] is too high: .* \+0.350 m .* \+-0.3 m"),
    ("feet overlapping", lambda d: d["steps"][0].update(
        pose=[0.1, -0.05, 0.0, 0.0]),
     r"steps\[0\]: the left foot overlaps the right \(stance\) foot"),
    ("initial feet overlapping", lambda d: d["initial"].update(
        left_foot=[0.0, 0.0, 0.0, 0.3]),
     r"initial feet overlap"),
    ("unknown top-level key", lambda d: d.update(com_hieght_m=0.8),
     r"unknown key\(s\) \['com_hieght_m'\] in plan"),
    ("unknown step key", lambda d: d["steps"][0].update(durration_s=1.0),
     r"unknown key\(s\) \['durration_s'\] in steps\[0\]"),
    ("unknown initial key", lambda d: d["initial"].update(pelvis=[0, 0, 1]),
     r"unknown key\(s\) \['pelvis'\] in initial"),
    ("missing key", lambda d: d["steps"][0].pop("pose"),
     r"missing key 'pose' in steps\[0\]"),
    ("bad foot", lambda d: d["steps"][0].update(foot="middle"),
     r"steps\[0\]\.foot must be 'left' or 'right'"),
    ("short pose", lambda d: d["steps"][0].update(pose=[0.2, 0.1, 0.0]),
     r"steps\[0\]\.pose must be a list of 4 numbers"),
    ("string number", lambda d: d.update(com_height_m="high"),
     r"com_height_m must be a number"),
    ("negative apex", lambda d: d["steps"][0].update(swing_apex_m=-0.1),
     r"steps\[0\]\.swing_apex_m must be >= 0"),
    ("no steps", lambda d: d.update(steps=[]),
     r"steps must be a non-empty list"),
]


@pytest.mark.parametrize("label,edit,message", BAD_PLANS,
                         ids=[b[0] for b in BAD_PLANS])
def test_bad_plan_gets_its_error(tmp_path, label, edit, message):
    """Each bad plan raises ThorInputError naming the file and the problem;
    the unedited plan loads (so the edit is what triggers the error)."""
    mut.FootstepPlan.load(_write(tmp_path, GOOD, "good.yaml"))
    path = _write(tmp_path, _mutated(edit))
    with pytest.raises(ThorInputError, match=message) as info:
        mut.FootstepPlan.load(path)
    assert str(path) in str(info.value)


def test_missing_file_and_malformed_yaml(tmp_path):
    with pytest.raises(ThorInputError, match=r"plan file .* does not exist"):
        mut.FootstepPlan.load(tmp_path / "nope.yaml")
    bad = _write(tmp_path, "initial: {left_foot: [0, 0.1, 0, 0]\nsteps: [",
                 "broken.yaml")
    with pytest.raises(ThorInputError, match=r"broken.yaml: malformed YAML"):
        mut.FootstepPlan.load(bad)
    top = _write(tmp_path, "- 1\n- 2\n", "list.yaml")
    with pytest.raises(ThorInputError, match=r"the plan must be a mapping"):
        mut.FootstepPlan.load(top)
    binary = tmp_path / "bin.yaml"
    binary.write_bytes(b"\xff\xfe\x00bad")
    with pytest.raises(ThorInputError, match=r"bin.yaml"):
        mut.FootstepPlan.load(binary)


def test_start_times_lengthen_double_support(tmp_path):
    """A start_s after the previous step ends lengthens the double support."""
    d = _mutated(lambda d: d["steps"][1].update(start_s=1.5))
    plan = mut.FootstepPlan.load(_write(tmp_path, d))
    ph = plan.phases()
    assert ph[2].t_start == pytest.approx(1.0)
    assert ph[2].t_end == pytest.approx(1.83)
    assert plan.duration_s == pytest.approx(2.83)
