"""``thor-drake dcm-plan`` and ``thor-drake bench dcm``: files written whole,
bad input exits 2 with one line and no partial files."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from thor_drake.cli import main

PLANS = Path(__file__).resolve().parents[1] / "diagrams" / "plans"
STAIRS = PLANS / "fig4_5_stairs.yaml"
KEYS = ("t", "ecmp", "vrp", "omega", "omega_dot", "dcm", "dcm_dot", "com",
        "com_dot")


def test_dcm_plan_writes_npz_plot_and_json(tmp_path, capsys):
    out, png = tmp_path / "traj.npz", tmp_path / "plan.png"
    rc = main(["dcm-plan", str(STAIRS), "--out", str(out), "--plot",
               str(png), "--json", "--repeat", "2"])
    assert rc == 0
    r = json.loads(capsys.readouterr().out)
    assert r["horizon_s"] == pytest.approx(5.0)
    assert r["plan_ms"] > 0 and r["mpc_steps"] == 100
    assert r["consistency"]["junction_gap_m"] < 1e-3
    assert r["consistency"]["com_height_error_max_m"] < 0.01
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with np.load(out) as z:
        assert set(z.files) == set(KEYS)
        K = len(z["t"])
        assert K == 1001
        for k in ("ecmp", "vrp", "dcm", "dcm_dot", "com", "com_dot"):
            assert z[k].shape == (K, 3)
        assert z["omega"].shape == z["omega_dot"].shape == (K,)
        np.testing.assert_allclose(z["dcm"][0], z["com"][0])   # at rest
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.png",
                                                          "traj.npz"]


def test_constant_omega_flag(tmp_path, capsys):
    out = tmp_path / "c.npz"
    assert main(["dcm-plan", str(PLANS / "flat_4_steps.yaml"),
                 "--constant-omega", "--out", str(out), "--repeat", "1"]) == 0
    assert "samples" in capsys.readouterr().out
    with np.load(out) as z:
        assert np.ptp(z["omega"]) == 0.0 and np.all(z["omega_dot"] == 0)
        assert z["omega"][0] == pytest.approx(np.sqrt(9.81 / 0.8))


def _bad_plan(tmp_path):
    data = yaml.safe_load(STAIRS.read_text())
    data["steps"][2]["duration_s"] = -1.0
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def _infeasible_plan(tmp_path):
    data = yaml.safe_load(STAIRS.read_text())
    data["single_support_com_height_m"] = 0.02
    p = tmp_path / "low.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


@pytest.mark.parametrize("case,message", [
    ("bad", r"steps\[2\]\.duration_s must be > 0"),
    ("infeasible", r"not above the eCMP at t = "),
    ("missing", r"does not exist"),
    ("no_dir", r"directory .* does not exist"),
])
def test_bad_input_exits_2_without_files(tmp_path, capsys, case, message):
    """Each bad input: exit 2, one line on stderr naming the problem, and
    no output (or temporary) file left behind."""
    plan = {"bad": _bad_plan, "infeasible": _infeasible_plan,
            "missing": lambda p: p / "nope.yaml",
            "no_dir": lambda p: STAIRS}[case](tmp_path)
    outdir = tmp_path / ("missing_dir" if case == "no_dir" else "out")
    if case != "no_dir":
        outdir.mkdir()
    rc = main(["dcm-plan", str(plan), "--out", str(outdir / "t.npz"),
               "--plot", str(outdir / "t.png"), "--json"])
    err = capsys.readouterr()
    assert rc == 2
    assert err.out == ""
    lines = err.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("thor-drake: error: ")
    import re
    assert re.search(message, lines[0])
    assert not outdir.exists() or list(outdir.iterdir()) == []


def test_cli_entry_point_exit_code(tmp_path):
    """The installed command path: exit status 2 and a single line."""
    p = subprocess.run([sys.executable, "-m", "thor_drake.cli", "dcm-plan",
                        str(_bad_plan(tmp_path))], capture_output=True,
                       text=True)
    assert p.returncode == 2
    assert p.stderr.count("\n") == 1 and "Traceback" not in p.stderr


def test_bench_dcm_json(capsys):
    """bench dcm reports both planners and their ratio (not asserted on
    speed; timings are never asserted)."""
    assert main(["bench", "dcm", "--json", "--repeat", "3"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["horizon_s"] == pytest.approx(6.0)
    assert r["samples"] == 1201 and r["mpc_steps"] == 100
    assert r["ratio_dcm_over_zmp"] == pytest.approx(
        r["dcm_plan_ms"] / r["zmp_planner_ms"])
    # Same footsteps, same ZMP: the two CoM plans agree to a few mm.
    assert r["com_xy_max_diff_vs_zmp_planner_m"] < 0.01
