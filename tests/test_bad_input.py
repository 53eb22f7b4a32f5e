"""Bad input, bounded work and rates: every case ends in one line
``thor-drake: error: ...`` naming the key the user typed (exit code 2),
before any work; valid spellings that used to fail now load."""

import errno
import os
from pathlib import Path

import pytest
import yaml

from thor_drake import cli
from thor_drake import scenario as mut
from thor_drake import schema
from thor_drake.errors import ThorInputError

REPO = Path(__file__).resolve().parent.parent
STAND = REPO / "diagrams" / "stand.yaml"
STAND_DOUBLE = REPO / "diagrams" / "stand_double.yaml"
FLAT_PLAN = REPO / "diagrams" / "plans" / "flat_4_steps.yaml"


def cli_error(argv, capsys) -> str:
    """Runs the CLI; asserts exit 2 and a single error line; returns it."""
    code = cli.main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert code == cli.EXIT_INPUT_ERROR, err
    assert err.startswith("thor-drake: error: "), err
    assert len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    return err.strip()


def run_file_error(text, tmp_path, capsys, *extra) -> str:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    return cli_error(["run", path, *extra], capsys)


# ---------------------------------------------------------------------------
# Malformed or unusual YAML
# ---------------------------------------------------------------------------
def test_bare_tag_needs_a_mapping(tmp_path, capsys):
    err = run_file_error("terrain: !Grass\n", tmp_path, capsys)
    assert "terrain: !Grass needs a mapping" in err
    assert "!Grass {}" in err


@pytest.mark.parametrize("text, overrides", [
    ("plant:\n", []),
    ("random_seed: 0\n", ["plant="]),
])
def test_null_section_is_an_error_naming_it(text, overrides, tmp_path,
                                            capsys):
    args = [a for o in overrides for a in ("--set", o)]
    err = run_file_error(text, tmp_path, capsys, *args)
    assert "plant: expected a mapping of fields, got nothing" in err
    # An optional block may be null: no push.
    assert mut.load_scenario(text="push:\n").push is None


def test_block_style_set_value_is_refused(capsys):
    err = cli_error(["run", STAND, "--set",
                     "plant=\n  time_step: 0.002\n  contact_model: point"],
                    capsys)
    assert "--set plant: the value must be on one line" in err


def test_deep_nesting_is_refused_before_recursing(tmp_path, capsys):
    deep = "[" * 20000 + "]" * 20000
    err = run_file_error(f"initial: {{xy_m: {deep}}}\n", tmp_path, capsys)
    assert f"nested deeper than {schema.MAX_YAML_DEPTH}" in err
    with pytest.raises(ThorInputError, match="nested deeper"):
        mut.load_scenario(text="random_seed: 0\n",
                          overrides=[f"initial.xy_m={deep}"])


def test_alias_bomb_is_refused():
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for i in range(1, 7):
        prev = f"*a{i - 1}"
        lines.append(f"a{i}: &a{i} [{', '.join([prev] * 10)}]")
    text = "\n".join("_" + line for line in lines) + "\n"
    with pytest.raises(ThorInputError, match="expands to more than"):
        mut.load_scenario(text=text)


@pytest.mark.parametrize("text, field, value, override", [
    ("simulation_duration: 6e1\n", "simulation_duration", 60.0,
     "simulation_duration=6e1"),
    ("terrain: !Grass {point_stiffness: 3.0e4}\n", "terrain.point_stiffness",
     3.0e4, "terrain=!Grass {point_stiffness: 3.0e4}"),
    ("plant: {time_step: 5E-4}\nactuation: {bus_rate_hz: 5e2}\n",
     "plant.time_step", 5e-4, "plant.time_step=5E-4"),
])
def test_exponent_floats_load_as_numbers(text, field, value, override):
    s = mut.load_scenario(text=text)
    obj = s
    for part in field.split("."):
        obj = getattr(obj, part)
    assert obj == value
    base = "random_seed: 0\n"
    assert mut.load_scenario(text=base, overrides=[override]) == \
        mut.load_scenario(text=base + text)


def test_exponent_floats_in_a_plan(tmp_path):
    from thor_drake.planning.footsteps import FootstepPlan

    data = yaml.safe_load(FLAT_PLAN.read_text())
    data["dt_s"] = "4e-3"
    path = tmp_path / "plan.yaml"
    path.write_text(yaml.safe_dump(data).replace("'4e-3'", "4e-3"))
    assert FootstepPlan.load(path).dt_s == 4e-3


@pytest.mark.parametrize("text", ["", "# nothing here\n", "\n\n"])
def test_empty_scenario_means_defaults(text, tmp_path):
    assert mut.load_scenario(text=text) == mut.Scenario()
    path = tmp_path / "empty.yaml"
    path.write_text(text)
    assert mut.load_scenario(path, overrides=["random_seed=3"]) == \
        mut.Scenario(random_seed=3)


def test_set_inside_a_missing_optional_block_creates_it():
    s = mut.load_scenario(STAND, overrides=["push.force_n=[1,0,0]"])
    assert s.push == mut.Push(force_n=[1.0, 0.0, 0.0])
    # Inside a default tagged union: the default member, not the first.
    s = mut.load_scenario(text="random_seed: 0\n",
                          overrides=["actuation.bus_rate_hz=250"])
    assert type(s.actuation).__name__ == "IdealActuation"
    assert s.actuation.bus_rate_hz == 250.0


def test_set_merges_into_the_files_tagged_block(tmp_path):
    path = tmp_path / "grass.yaml"
    path.write_text("terrain: !Grass {point_stiffness: 2.0e4}\n")
    s = mut.load_scenario(path, overrides=["terrain.friction=0.5"])
    assert type(s.terrain).__name__ == "Grass"
    assert (s.terrain.friction, s.terrain.point_stiffness) == (0.5, 2.0e4)


@pytest.mark.parametrize("override, message", [
    ("terrain=!Grass", "terrain: !Grass needs a mapping"),
    ("plant=[1]", "plant: expected a mapping of fields, got [1]"),
    ("plant=!Foo {}", "plant: unexpected tag !Foo"),
])
def test_messages_name_the_key_typed(override, message, capsys):
    err = cli_error(["run", STAND, "--set", override], capsys)
    assert message in err
    for internal in ("_Holder", " x:", "'x'", "PlantSettings"):
        assert internal not in err


def test_long_bad_values_are_cut(capsys):
    err = cli_error(["run", STAND, "--set",
                     "plant.contact_model=" + "q" * 500], capsys)
    assert "plant.contact_model" in err
    assert "qqq..." in err and "q" * 61 not in err


# ---------------------------------------------------------------------------
# Ranges
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("text, message", [
    ("random_seed: -1\n", "random_seed must be an integer in [0, 2^32 - 1]"),
    ("random_seed: 4294967296\n", "random_seed must be an integer in"),
    ("plant: {contact_model: hydroelastic}\n",
     "plant.contact_model must be one of 'point', "
     "'hydroelastic_with_fallback', got 'hydroelastic'"),
    ("initial: {crouch_rad: 100}\n", "initial.crouch_rad must be in "
     "[0, 0.95]"),
    ("terrain: !Gravel {piece_size_max: 100}\n",
     "terrain.piece_size_max must be <= 0.1 m"),
    ("metrics: {fall_pelvis_height_min_m: -0.1}\n",
     "metrics.fall_pelvis_height_min_m must be >= 0"),
    ("metrics: {fall_pelvis_height_min_m: 0.9, "
     "fall_pelvis_height_max_m: 1.5}\n",
     "metrics.fall_pelvis_height_min_m must be below 0.88 m"),
    ("simulation_duration: 1.0\nmetrics: {sample_period_s: 2.0}\n",
     "metrics.sample_period_s (2 s) is longer than the run "
     "(simulation_duration 1 s)"),
])
def test_out_of_range_values(text, message, tmp_path, capsys):
    assert message in run_file_error(text, tmp_path, capsys)


def test_negative_estimator_noise(capsys):
    err = cli_error(["run", STAND_DOUBLE, "--set",
                     "controller.estimator.joint_accel_std=-1"], capsys)
    assert "controller.estimator.joint_accel_std must be >= 0" in err


def test_bench_wbc_seed(capsys):
    err = cli_error(["bench", "wbc", "--seed", "-1"], capsys)
    assert "--seed must be an integer in [0, 2^32 - 1]" in err


# ---------------------------------------------------------------------------
# Rates
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("override, key", [
    ("sensors.rate_hz=2000", "sensors.rate_hz"),
    ("controller.rate_hz=1500", "controller.rate_hz"),
    ("controller.estimator.rate_hz=4000", "controller.estimator.rate_hz"),
])
def test_rates_no_faster_than_the_plant(override, key, capsys):
    err = cli_error(["run", STAND_DOUBLE, "--set", override], capsys)
    assert f"{key} = " in err and "shorter than plant.time_step" in err
    # Slower rates need not be whole multiples of the plant step.
    s = mut.load_scenario(STAND_DOUBLE, overrides=[f"{key}=300"])
    assert s.controller.rate_hz in (150.0, 300.0)


# ---------------------------------------------------------------------------
# Bounded work
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("argv, message", [
    (["run", STAND, "--duration", "1e9"], "--duration must be <= 600 s"),
    (["run", STAND, "--set", "simulation_duration=1e9"],
     "simulation_duration must be <= 600 s"),
    (["run", STAND, "--set", "metrics.sample_period_s=1e-6"],
     "metrics.sample_period_s = 1e-06 s gives 5000000 samples"),
    (["run", STAND, "--set", "plant.time_step=1e-7"],
     "plant.time_step must be >= 0.0001 s"),
    (["run", STAND, "--set", "terrain=!Gravel {num_pieces: 20000}"],
     "terrain.num_pieces must be <= 3200"),
    (["joint", "chirp", "--duration", "inf"], "--duration must be positive"),
    (["joint", "chirp", "--duration", "601"], "--duration must be <= 600"),
    (["joint", "impedance-id", "--duration", "inf"],
     "--duration must be positive"),
    (["dcm-plan", FLAT_PLAN, "--repeat", "100000000"],
     "--repeat must be an integer in [1, 1000]"),
    (["bench", "wbc", "--ticks", "1000000000"],
     "--ticks must be an integer in [10, 20000]"),
])
def test_sizes_are_bounded_before_any_work(argv, message, capsys):
    assert message in cli_error(argv, capsys)


def _plan_file(tmp_path, edit):
    data = yaml.safe_load(FLAT_PLAN.read_text())
    edit(data)
    path = tmp_path / "plan.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["steps"][0].update(duration_s=1e6),
     "steps[0] ends at 1e+06 s; a plan may last at most 600 s"),
    (lambda d: d.update(final_double_support_s=599.0),
     "the plan lasts 602.2 s"),
    (lambda d: d.update(dt_s=1e-7), "dt_s must be >= 0.0005 s"),
    (lambda d: d.update(steps=d["steps"] * 600),
     "steps: at most 2000 steps, got 2400"),
])
def test_plan_size_is_bounded(edit, message, tmp_path, capsys):
    path = _plan_file(tmp_path, edit)
    out = tmp_path / "traj.npz"
    err = cli_error(["dcm-plan", path, "--out", out, "--repeat", "1"],
                    capsys)
    assert message in err
    assert not out.exists()


def test_plan_samples_are_bounded(tmp_path, capsys):
    def many(d):
        steps = []
        for i in range(500):
            left = i % 2 == 0
            steps.append({"foot": "left" if left else "right",
                          "pose": [0.25 * (i + 1), 0.1 if left else -0.1,
                                   0.0, 0.0],
                          "duration_s": 0.8, "double_support_s": 0.2})
        d.update(steps=steps, dt_s=0.001)
    err = cli_error(["dcm-plan", _plan_file(tmp_path, many), "--repeat",
                     "1"], capsys)
    assert "gives 400800 samples; at most 200000" in err


# ---------------------------------------------------------------------------
# push-sweep
# ---------------------------------------------------------------------------
def test_push_sweep_zero_duration_push(tmp_path, capsys):
    path = tmp_path / "push.yaml"
    path.write_text(STAND_DOUBLE.read_text()
                    + "push: {time_s: 1.0, duration_s: 0.0}\n")
    err = cli_error(["push-sweep", path], capsys)
    assert "push.duration_s must be > 0 for push-sweep" in err
    err = cli_error(["push-sweep", STAND_DOUBLE, "--set",
                     "push.duration_s=0"], capsys)
    assert "push.duration_s must be > 0" in err


@pytest.mark.parametrize("argv, message", [
    (["--max-impulse", "inf"], "--max-impulse must be positive and finite"),
    (["--after", "nan"], "--after must be positive and finite"),
    (["--tolerance", "1e-9"], "--tolerance must be >= --max-impulse / 2048"),
    (["--after", "599"], "push.time_s + push.duration_s + --after must be "
     "<= 600 s"),
])
def test_push_sweep_flags(argv, message, capsys):
    assert message in cli_error(["push-sweep", STAND_DOUBLE, *argv], capsys)


# ---------------------------------------------------------------------------
# Output files
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("argv", [
    ["dcm-plan", FLAT_PLAN, "--repeat", "1", "--plot"],
    ["joint", "chirp", "--duration", "1", "--plot"],
    ["joint", "chirp", "--duration", "1", "--plot-velocity"],
    ["sea", "bode", "--plot"],
])
def test_unknown_image_format_before_any_work(argv, tmp_path, capsys):
    out = tmp_path / "x.xyz"
    err = cli_error(argv + [out], capsys)
    assert f"{argv[-1]} {out}: unknown image format '.xyz'" in err
    assert "png" in err
    assert not out.exists()


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs /proc")
def test_unwritable_special_directory(tmp_path, capsys):
    err = cli_error(["dcm-plan", FLAT_PLAN, "--repeat", "1", "--out",
                     "/proc/thor_drake_test.npz"], capsys)
    assert "cannot write /proc/thor_drake_test.npz" in err
    assert not os.path.exists("/proc/thor_drake_test.npz")


def test_full_disk_is_an_error_not_a_traceback(tmp_path, capsys,
                                               monkeypatch):
    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "replace", full)
    monkeypatch.setattr(os, "rename", full)
    out = tmp_path / "traj.npz"
    err = cli_error(["dcm-plan", FLAT_PLAN, "--repeat", "1", "--out", out],
                    capsys)
    assert f"cannot write {out}: No space left on device" in err
    assert not out.exists()


def test_run_api_bounds_the_duration():
    """run() from Python is bounded like the command line: a 1e9 s run is
    an input error before any work."""
    from thor_drake.run import run
    from thor_drake.scenario import load_scenario

    s = load_scenario(STAND)
    with pytest.raises(ThorInputError, match="duration must be <= 600"):
        run(scenario=s, duration=1e9)
