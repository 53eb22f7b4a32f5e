"""Scenario files: every file in diagrams/ loads, builds and steps; bad input
gets a one-line error naming the problem, exit code 2, and no output files."""

import json
from pathlib import Path

import numpy as np
import pytest

from thor_drake import cli
from thor_drake import scenario as mut
from thor_drake.errors import ThorInputError

REPO = Path(__file__).resolve().parent.parent
SCENARIOS = sorted(p for p in (REPO / "diagrams").glob("*.yaml"))


def test_there_are_scenarios():
    assert (REPO / "diagrams" / "stand.yaml") in SCENARIOS


def _pelvis_heights(result):
    """Pelvis height above the ground at every logged sample, and the
    nominal one (the initial height less the scenario's drop)."""
    built = result.built
    s = built.scenario
    plant = built.info.plant
    pelvis = plant.GetBodyByName("pelvis")
    z = result.built.loggers["state"].FindLog(result.context).data()[
        pelvis.floating_positions_start() + 6]
    ground = built.info.terrain.height_at(*s.initial.xy_m)
    return z - ground, z[0] - ground - s.initial.drop_height_m


CONTROLLER_SUBSYSTEMS = {
    "PostureHold": ("joint_position_desired_setpoint",
                    "joint_stiffness_setpoint"),
    "WholeBodyQp/Stand": ("state_estimator", "stand_behavior", "wbc"),
    "WholeBodyQp/Walk": ("state_estimator", "step_behavior", "wbc",
                         "log_walk_status", "log_ecmp_reference"),
}


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_every_scenario_loads_builds_and_steps(path):
    """Smoke test (the Drake hardware_sim ladder): load, build, simulate
    0.0625 s.  The diagram has the station, its controller's systems and
    the instrumentation; the station's setpoint inputs are all driven; the
    robot stays in one piece: finite state, the pelvis within 3 cm of its
    start, the torso upright, every joint slower than 10 rad/s."""
    from thor_drake.run import run

    scenario = mut.load_scenario(path, overrides=["metrics.settle_time_s=0"])
    result = run(scenario=scenario, duration=0.0625)
    m = result.metrics
    assert m["sim_time_s"] == pytest.approx(0.0625)
    built = result.built
    names = {s.get_name() for s in built.diagram.GetSystems()}
    controller = type(scenario.controller).__name__
    if controller == "WholeBodyQp":
        controller += "/" + type(scenario.controller.behavior).__name__
    expected = {"station", "contact_monitor", "log_state", "log_contact",
                "log_torque", "log_wrench_left", "log_wrench_right",
                *CONTROLLER_SUBSYSTEMS[controller]}
    assert expected <= names, expected - names
    inner = {s.get_name() for s in built.station.GetSystems()}
    assert {"plant", "sensors"} <= inner
    graph = built.diagram.GetGraphvizString()
    for port in ("joint_position_desired", "joint_velocity_desired",
                 "joint_torque_feedforward", "joint_stiffness",
                 "joint_damping"):
        assert built.station.GetInputPort(port).size() == 30
        assert port in graph
    plant = built.info.plant
    X = built.loggers["state"].FindLog(result.context).data()
    assert np.all(np.isfinite(X))
    height, _ = _pelvis_heights(result)
    assert np.max(np.abs(height - height[0])) < 0.03
    v = X[plant.num_positions() + built.info.joint_map.v_index]
    assert np.max(np.abs(v)) < 10.0
    assert m["torso_tilt_max_rad"] < 0.05
    assert m["fell"] is False


@pytest.mark.parametrize("name", ["stand.yaml", "stand_double.yaml"])
def test_short_stand_holds_its_weight_at_the_nominal_height(name):
    """0.5 s of each controller's stand: after 0.3 s the contact force is
    the weight within 3% and the pelvis within 2 cm of its nominal height;
    no joint above half its effort limit."""
    from thor_drake.run import run

    scenario = mut.load_scenario(REPO / "diagrams" / name,
                                 overrides=["metrics.settle_time_s=0.3"])
    result = run(scenario=scenario, duration=0.5)
    m = result.metrics
    assert m["steady_state"] is True and m["fell"] is False
    assert m["contact_force_z_over_weight"] == pytest.approx(1.0, abs=0.03)
    height, nominal = _pelvis_heights(result)
    t = result.built.loggers["state"].FindLog(
        result.context).sample_times()
    assert np.max(np.abs(height[t >= 0.3] - nominal)) < 0.02
    assert m["max_torque_ratio"] < 0.5


def test_defaults_round_trip_through_yaml():
    """The schema's defaults dump to YAML and load back unchanged."""
    text = mut.save_scenario(mut.Scenario())
    assert mut.load_scenario(text=text) == mut.Scenario()


def test_overrides_are_type_checked_and_applied():
    s = mut.load_scenario(REPO / "diagrams" / "stand.yaml",
                          overrides=["plant.time_step=0.002",
                                     "actuation.bus_rate_hz=250",
                                     "initial.xy_m=[0.5, 0.25]",
                                     "terrain=!Grass {}",
                                     "push={time_s: 2.0, force_n: [1, 2, 3]}"])
    assert s.plant.time_step == 0.002
    assert s.actuation.bus_rate_hz == 250.0
    assert s.initial.xy_m == [0.5, 0.25]
    assert type(s.terrain).__name__ == "Grass"
    assert s.push.time_s == 2.0 and s.push.force_n == [1.0, 2.0, 3.0]
    assert s.push.body == "torso"


@pytest.mark.parametrize("override, message", [
    ("plant.time_stepp=1", "unknown key 'plant.time_stepp'"),
    ("plant.time_step=abc", "plant.time_step: expected a number"),
    ("random_seed=1.5", "random_seed: expected an integer"),
    ("simulation_duration=-1", "simulation_duration must be >= 0"),
    ("terrain=!Lava {}", "unknown type !Lava"),
    ("noequals", "dotted.key=value"),
])
def test_bad_overrides(override, message):
    with pytest.raises(ThorInputError, match=message):
        mut.load_scenario(REPO / "diagrams" / "stand.yaml",
                          overrides=[override])


BAD_FILES = {
    "malformed": ("plant: {time_step: [0.001\n", "malformed YAML"),
    "unknown_key": ("plant:\n  time_stepp: 0.001\n",
                    "unknown key 'plant.time_stepp'"),
    "wrong_type": ("simulation_duration: soon\n",
                   "simulation_duration: expected a number"),
    "negative_duration": ("simulation_duration: -2.0\n",
                          "simulation_duration must be >= 0"),
    "negative_friction": ("terrain: !Cement {friction: -0.5}\n",
                          "friction"),
    "nan": ("simulation_duration: .nan\n", "must be finite"),
    "not_a_mapping": ("- 1\n- 2\n", "expected a mapping"),
    "bad_rate": ("actuation: {bus_rate_hz: 333.0}\n", "whole multiple"),
}


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_scenario_files_exit_2_with_one_line_and_no_outputs(
        case, tmp_path, capsys):
    text, message = BAD_FILES[case]
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    record, metrics = tmp_path / "out.html", tmp_path / "m.json"
    code = cli.main(["run", str(path), "--record", str(record),
                     "--metrics", str(metrics)])
    err = capsys.readouterr().err
    assert code == cli.EXIT_INPUT_ERROR
    assert message in err
    assert err.startswith("thor-drake: error: ")
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err
    assert not record.exists() and not metrics.exists()
    assert list(tmp_path.iterdir()) == [path]


def test_missing_file(capsys, tmp_path):
    code = cli.main(["run", str(tmp_path / "nope.yaml")])
    assert code == 2
    assert "file not found" in capsys.readouterr().err


def test_unwritable_output_fails_before_simulating(capsys, tmp_path):
    code = cli.main(["run", str(REPO / "diagrams" / "stand.yaml"),
                     "--metrics", str(tmp_path / "missing_dir" / "m.json")])
    err = capsys.readouterr().err
    assert code == 2 and "does not exist" in err


def test_negative_duration_flag(capsys):
    code = cli.main(["run", str(REPO / "diagrams" / "stand.yaml"),
                     "--duration", "-1"])
    assert code == 2 and "--duration" in capsys.readouterr().err


def _inlined_animations(html: str) -> int:
    """Counts the inlined Meshcat commands that carry an animation: the
    static page embeds each command as base64 msgpack
    and has none without PublishRecording()."""
    import base64
    import re

    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,'
                       r'([A-Za-z0-9+/=]+)"\)', html)
    return sum(b"set_animation" in base64.b64decode(b) for b in blobs)


def test_run_writes_recording_and_metrics(tmp_path, capsys):
    """The README's main job, shortened: both files written, whole, and
    the metrics those of a standing robot."""
    record, metrics = tmp_path / "out.html", tmp_path / "m.json"
    code = cli.main(["run", str(REPO / "diagrams" / "stand.yaml"),
                     "--duration", "0.5", "--record", str(record),
                     "--metrics", str(metrics),
                     "--set", "metrics.settle_time_s=0.3"])
    assert code == 0
    data = json.loads(metrics.read_text())
    for key in ("sim_time_s", "wall_time_s", "real_time_factor", "fell"):
        assert key in data
    assert data["sim_time_s"] == pytest.approx(0.5)
    assert data["fell"] is False
    assert data["contact_force_z_over_weight"] == pytest.approx(1.0,
                                                                abs=0.03)
    html = record.read_text()
    assert html.rstrip().endswith("</html>")
    assert _inlined_animations(html) == 1
    assert json.loads(capsys.readouterr().out) == data


def test_schema_reference_is_current():
    """docs/scenarios.md is generated from the dataclasses: regenerate it
    with `python -m thor_drake.schema_doc > docs/scenarios.md`."""
    from thor_drake import schema_doc

    assert (REPO / "docs" / "scenarios.md").read_text() == \
        schema_doc.render()


def test_graphviz_output_names_the_layers(tmp_path):
    out = tmp_path / "thor.dot"
    code = cli.main(["run", str(REPO / "diagrams" / "stand_sea.yaml"),
                     "--duration", "0", "--graphviz", str(out)])
    assert code == 0
    dot = out.read_text()
    assert dot.startswith("digraph")
    for name in ("station", "sea_bank", "sea_force_controller",
                 "joint_impedance", "joint_state_estimator", "can_bus"):
        assert name in dot
