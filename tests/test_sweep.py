"""``thor-drake sweep``: the sweep file, its cases, bisection, failures,
resuming and the outputs.

Most tests replace the simulation by :func:`fake_run`, a function of the
overrides with a known answer (a push survives below a limit that depends
on its direction), so the grid, random, bisection, failure and resume
logic is checked exactly and fast; the scenario files are still loaded
and checked as in a real sweep.  One test runs two short real runs
end to end."""

import csv
import json
import math
import os
import signal
import time
from pathlib import Path

import pytest

from thor_drake import cli
from thor_drake import sweep as mut
from thor_drake.errors import ThorInputError

REPO = Path(__file__).resolve().parent.parent
STAND = REPO / "diagrams" / "stand.yaml"
STAND_DOUBLE = REPO / "diagrams" / "stand_double.yaml"
WALK = REPO / "diagrams" / "walk_cement.yaml"

#: The fake robot's largest survived force (N) pushed along +x; along
#: direction angle a it survives LIMIT_X * (1 + 0.5 cos a) / 1.5.
LIMIT_X = 150.0


def fake_limit(direction_xy) -> float:
    a = math.atan2(direction_xy[1], direction_xy[0])
    return LIMIT_X * (1 + 0.5 * math.cos(a)) / 1.5


def fake_run(spec):
    """Falls when the push force exceeds :func:`fake_limit`; raises for
    terrain.friction 0.3; its process dies for friction 0.2 (exit code 3)
    and 0.1 (SIGKILL); sleeps for 0.05 (timeout tests)."""
    o = dict(spec["overrides"])
    friction = o.get("terrain.friction")
    if friction == 0.3:
        raise RuntimeError("the contact solver diverged")
    if friction == 0.2:
        os._exit(3)
    if friction == 0.1:
        os.kill(os.getpid(), signal.SIGKILL)
    if friction == 0.05:
        time.sleep(60)
    f = o.get("push.force_n", [0.0, 0.0, 0.0])
    mag = math.hypot(f[0], f[1])
    fell = mag > 0 and mag > fake_limit(f)
    CALLS.append(spec["id"])
    return {"fell": fell, "sim_time_s": spec["duration_s"],
            "push_force_norm_n": mag, "steps": [{"index": 0}],
            "seed_seen": o.get("random_seed")}


#: Ids of the runs fake_run ran in this process (inline executor).
CALLS = []


class Interrupt(Exception):
    pass


def write_sweep(tmp_path, text, name="sweep.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def stand_sweep(tmp_path, body, scenario=STAND):
    return write_sweep(tmp_path, f"scenario: {scenario}\nduration_s: 0.3\n"
                       "fixed:\n  metrics.settle_time_s: 0.1\n"
                       "  push.time_s: 0.1\n" + body)


def run_inline(path, out, run_fn=fake_run):
    return mut.run_sweep(path, out, executor=mut.InlineExecutor(run_fn),
                         progress=False)


@pytest.fixture(autouse=True)
def _clear_calls():
    CALLS.clear()


# ---------------------------------------------------------------------------
# The sweep file and its cases
# ---------------------------------------------------------------------------
def test_grid_is_every_combination_with_the_fixed_keys(tmp_path):
    path = stand_sweep(tmp_path, """\
axes:
  push.force_n: [[80.0, 0.0, 0.0], [0.0, 60.0, 0.0]]
  terrain.friction: [0.5, 0.7, 0.9]
""")
    plan = mut.plan_sweep(path)
    assert len(plan.cases) == 6
    combos = {(tuple(c.overrides["push.force_n"]),
               c.overrides["terrain.friction"]) for c in plan.cases}
    assert combos == {(f, mu) for f in [(80.0, 0.0, 0.0), (0.0, 60.0, 0.0)]
                      for mu in (0.5, 0.7, 0.9)}
    assert all(c.overrides["push.time_s"] == 0.1 for c in plan.cases)
    assert plan.duration_s == 0.3 and plan.success == "not_fell"
    ids = {plan.run_spec(c.overrides)["id"] for c in plan.cases}
    assert len(ids) == 6


STAND_SEA = REPO / "diagrams" / "stand_double_sea.yaml"


def test_linked_keys_vary_together_crossed_with_the_axes(tmp_path):
    """A breakaway friction and a kinetic one that must not exceed it:
    static 0 alone would fail against the default kinetic 150 N, so the
    pairs are loaded together, and each pair is crossed with the grid."""
    path = stand_sweep(tmp_path, """\
axes:
  terrain.friction: [0.5, 0.9]
linked:
  actuation.sea.static_friction: [0.0, 100.0, 200.0]
  actuation.sea.coulomb_friction: [0.0, 75.0, 150.0]
""", scenario=STAND_SEA)
    plan = mut.plan_sweep(path)
    assert len(plan.cells) == 6 and len(plan.cases) == 6
    triples = {(c.overrides["terrain.friction"],
                c.overrides["actuation.sea.static_friction"],
                c.overrides["actuation.sea.coulomb_friction"])
               for c in plan.cases}
    assert triples == {(mu, fs, fc) for mu in (0.5, 0.9)
                       for fs, fc in ((0.0, 0.0), (100.0, 75.0),
                                      (200.0, 150.0))}
    summary = run_inline(path, tmp_path / "out")
    assert summary["axes"] == ["terrain.friction",
                               "actuation.sea.static_friction"]
    assert [c["runs"] for c in summary["cells"]] == [1] * 6
    table = (tmp_path / "out" / "summary.md").read_text()
    assert ("| terrain.friction | actuation.sea.static_friction | "
            "actuation.sea.coulomb_friction | runs |") in table
    assert "| 0.5 | 100 | 75 | 1 |" in table


@pytest.mark.parametrize("body, message", [
    ("linked:\n  actuation.sea.static_friction: [0.0, 100.0]\n"
     "  actuation.sea.coulomb_friction: [0.0]\n",
     "linked: every key needs the same number of values"),
    ("linked:\n  actuation.sea.static_friction: [200.0, 100.0]\n"
     "  actuation.sea.coulomb_friction: [150.0, 150.0]\n",
     r"linked\[1\]: .*coulomb_friction must not exceed static_friction"),
    ("axes:\n  actuation.sea.static_friction: [200.0]\n"
     "linked:\n  actuation.sea.static_friction: [200.0]\n",
     "axes 'actuation.sea.static_friction' and linked"),
])
def test_bad_linked_keys_fail_up_front(tmp_path, body, message):
    path = stand_sweep(tmp_path, body, scenario=STAND_SEA)
    with pytest.raises(ThorInputError, match=message):
        mut.plan_sweep(path)


def test_scenario_path_is_relative_to_the_sweep_file(tmp_path):
    sub = tmp_path / "a" / "b"
    sub.mkdir(parents=True)
    (tmp_path / "a" / "s.yaml").write_text(STAND.read_text())
    path = write_sweep(sub, "scenario: ../s.yaml\nduration_s: 0\n")
    plan = mut.plan_sweep(path)
    assert plan.scenario_path == (tmp_path / "a" / "s.yaml").resolve()
    # The same sweep one folder higher does not find it.
    path = write_sweep(tmp_path / "a", "scenario: ../s.yaml\n")
    with pytest.raises(ThorInputError, match="file not found"):
        mut.plan_sweep(path)


def test_push_keys_create_the_push_block():
    """stand.yaml has no push: setting push.* creates one with the
    defaults for the keys not set."""
    from thor_drake.scenario import Push, load_scenario

    assert load_scenario(STAND).push is None
    s = load_scenario(STAND, overrides=[
        mut.override_text("push.force_n", [80.0, 0.0, 0.0])])
    assert s.push.force_n == [80.0, 0.0, 0.0]
    assert s.push.duration_s == Push().duration_s


@pytest.mark.parametrize("text, key", [
    ("axis:\n  terrain.friction: [0.5]\n", "'axis'"),
    ("random: {seed: 0, cout: 3}\n", "'random.cout'"),
    ("bisect: {key: push.force_n, hihg: 3}\n", "'bisect.hihg'"),
    ("random: {axes: {terrain.friction: {uniforme: [0, 1]}}}\n",
     "'random.axes.terrain.friction.uniforme'"),
])
def test_unknown_sweep_key_is_an_error_naming_it(tmp_path, text, key):
    path = stand_sweep(tmp_path, text)
    with pytest.raises(ThorInputError, match="unknown key " + key):
        mut.load_sweep(path)


@pytest.mark.parametrize("section", [
    "axes:\n  push.forse_n: [[1.0, 0.0, 0.0]]\n",
    "random: {axes: {push.forse_n: {choice: [[1.0, 0.0, 0.0]]}}}\n",
    "bisect: {key: push.forse_n, direction: [1, 0, 0], low: 0, high: 9, "
    "tolerance: 1}\n",
])
def test_typo_in_a_scenario_key_fails_before_any_run(tmp_path, capsys,
                                                      section):
    path = stand_sweep(tmp_path, section)
    out = tmp_path / "out"
    with pytest.raises(ThorInputError, match="unknown key 'push.forse_n'"):
        run_inline(path, out)
    assert CALLS == [] and not out.exists()
    code = cli.main(["sweep", str(path), "--out", str(out)])
    err = capsys.readouterr().err
    assert code == cli.EXIT_INPUT_ERROR
    assert err.startswith("thor-drake: error: ") and "push.forse_n" in err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


#: The fixed block of most sweeps below.
FIXED = "fixed: {metrics.settle_time_s: 0.1, push.time_s: 0.1}\n"


@pytest.mark.parametrize("body, message", [
    (FIXED + "axes:\n  terrain.friction: [0.5, abc]\n",
     "axes.terrain.friction: terrain.friction: expected a number"),
    (FIXED + "axes:\n  initial.crouch_rad: [0.5, 2.0]\n",
     "axes.initial.crouch_rad: initial.crouch_rad must be in"),
    (FIXED + "axes:\n  terrain.friction: []\n",
     "axes.terrain.friction: needs at least one value"),
    ("fixed: {metrics.settle_time_s: 0.1, push.force_n: [50.0, 0, 0]}\n"
     "axes:\n  push.time_s: [0.1, 0.3]\n", "would never act"),
    (FIXED + "axes:\n  push.time_s: [0.1]\n",
     "fixed 'push.time_s' and axes 'push.time_s' set the same"),
    (FIXED + "axes:\n  push: [abc]\n", "set the same scenario field"),
    (FIXED + "random: {axes: {terrain.friction: {uniform: [1, 0]}}}\n",
     "low <= high"),
    (FIXED + "random: {axes: {terrain.friction: {uniform: [0, 1], "
     "choice: [1]}}}\n", "exactly one of"),
    (FIXED + "bisect: {key: push.force_n, low: 0, high: 9, tolerance: 1}"
     "\n", "bisect: push.force_n: expected a list"),
    (FIXED + "bisect: {key: push.force_n, direction: [0, 0, 0], high: 9}"
     "\n", "must not be zero"),
    (FIXED + "bisect: {key: push.force_n, direction: [1, 0], high: 9}\n",
     "bisect: push.force_n must be"),
    (FIXED + "bisect: {key: push.force_n, direction: [1, 0, 0], high: "
     "4000, tolerance: 0.01}\n", "tolerance must be >="),
    (FIXED + "success: walk_completed\n",
     "needs a scenario with behavior: !Walk"),
    (FIXED + "success: fell\n", "success must be one of"),
])
def test_bad_values_fail_up_front(tmp_path, body, message):
    path = write_sweep(tmp_path, f"scenario: {STAND}\nduration_s: 0.3\n"
                       + body)
    with pytest.raises(ThorInputError, match=message):
        mut.plan_sweep(path)


def test_duration_too_short_for_the_metrics_is_an_error(tmp_path):
    path = write_sweep(tmp_path, f"scenario: {STAND}\nduration_s: 0.3\n")
    with pytest.raises(ThorInputError, match="duration_s 0.3 s is shorter "
                       "than metrics.settle_time_s"):
        mut.plan_sweep(path)


def test_random_samples_are_seeded_and_the_same_in_every_cell(tmp_path):
    body = """\
axes:
  terrain.friction: [0.5, 0.9]
random:
  seed: {seed}
  count: 5
  axes:
    initial.crouch_rad: {{uniform: [0.4, 0.6]}}
    random_seed: {{integers: [0, 2]}}
    plant.contact_model: {{choice: [point, hydroelastic_with_fallback]}}
"""
    plan = mut.plan_sweep(stand_sweep(tmp_path, body.format(seed=7)))
    assert len(plan.cases) == 10
    by_cell = {}
    for c in plan.cases:
        by_cell.setdefault(c.cell, []).append(c.sample_params)
    assert by_cell[0] == by_cell[1]
    samples = by_cell[0]
    assert all(0.4 <= s["initial.crouch_rad"] <= 0.6 for s in samples)
    assert all(s["random_seed"] in (0, 1, 2) for s in samples)
    assert all(s["plant.contact_model"] in
               ("point", "hydroelastic_with_fallback") for s in samples)
    assert len({s["initial.crouch_rad"] for s in samples}) == 5
    again = mut.plan_sweep(stand_sweep(tmp_path, body.format(seed=7)))
    assert [c.sample_params for c in again.cases] == \
        [c.sample_params for c in plan.cases]
    other = mut.plan_sweep(stand_sweep(tmp_path, body.format(seed=8)))
    assert [c.sample_params for c in other.cases] != \
        [c.sample_params for c in plan.cases]


# ---------------------------------------------------------------------------
# Bisection
# ---------------------------------------------------------------------------
DIRECTIONS = [[1, 0, 0], [1, 1, 0], [0, 1, 0], [-1, 1, 0], [-1, 0, 0],
              [-1, -1, 0], [0, -1, 0], [1, -1, 0]]


def bisect_sweep(tmp_path, low=0.0, high=400.0, tol=5.0,
                 directions=DIRECTIONS):
    return write_sweep(tmp_path, f"""\
scenario: {STAND}
duration_s: 0.3
fixed:
  metrics.settle_time_s: 0.1
  push.time_s: 0.1
  push.duration_s: 0.2
bisect:
  key: push.force_n
  directions: {json.dumps(directions)}
  low: {low}
  high: {high}
  tolerance: {tol}
""")


def test_bisection_brackets_the_limit_per_direction(tmp_path):
    out = tmp_path / "out"
    summary = run_inline(bisect_sweep(tmp_path), out)
    cases = summary["cases"]
    assert len(cases) == 8
    for c, d in zip(cases, DIRECTIONS):
        true = fake_limit(d)
        lo, hi = c["bracket"]
        assert c["status"] == "bracketed"
        assert lo <= true < hi and hi - lo <= 5.0
        assert c["limit"] == lo
        assert c["limit_impulse_ns"] == pytest.approx(0.2 * lo)
        norm = math.hypot(d[0], d[1])
        assert c["direction"][:2] == pytest.approx([d[0] / norm,
                                                    d[1] / norm])
    # The zero push is the same run for every direction: run once.
    assert len(CALLS) == len(set(CALLS))
    assert sum(c["probes"] for c in cases) == len(CALLS) + 7
    assert (out / "limits.png").exists()
    assert (out / "limits_polar.png").exists()
    rows = list(csv.DictReader(open(out / "runs.csv")))
    assert len(rows) == sum(c["probes"] for c in cases)
    assert {r["kind"] for r in rows} == {"bisect"}


def test_bisection_ends_survived_high_or_failed_low(tmp_path):
    # Along +x the limit is 150 N: 100-140 all survive, 200-300 all fail.
    s = run_inline(bisect_sweep(tmp_path, 100, 140, 5, [[1, 0, 0]]),
                   tmp_path / "a")
    (c,) = s["cases"]
    assert c["status"] == "survived_high" and c["limit"] == 140
    assert c["probes"] == 2
    s = run_inline(bisect_sweep(tmp_path, 200, 300, 5, [[1, 0, 0]]),
                   tmp_path / "b")
    (c,) = s["cases"]
    assert c["status"] == "failed_low" and c["limit"] is None
    assert c["probes"] == 1
    # One direction: no polar plot.
    assert not (tmp_path / "b" / "limits_polar.png").exists()


def test_bisection_of_a_scalar_key(tmp_path):
    path = write_sweep(tmp_path, f"""\
scenario: {STAND}
duration_s: 0.3
fixed:
  metrics.settle_time_s: 0.1
  push.time_s: 0.1
  push.force_n: [1.0, 0.0, 0.0]
bisect: {{key: push.duration_s, low: 0.01, high: 1.0, tolerance: 0.01}}
""")

    s = run_inline(path, tmp_path / "out", run_fn=duration_run)
    (c,) = s["cases"]
    lo, hi = c["bracket"]
    assert lo <= 0.37 < hi and hi - lo <= 0.01


def duration_run(spec):
    o = dict(spec["overrides"])
    return {"fell": o["push.duration_s"] > 0.37}


# ---------------------------------------------------------------------------
# Failures, crashes, resuming
# ---------------------------------------------------------------------------
def test_a_failed_run_is_a_recorded_result(tmp_path):
    path = stand_sweep(tmp_path, """\
axes:
  terrain.friction: [0.3, 0.8]
  push.force_n: [[100.0, 0.0, 0.0], [200.0, 0.0, 0.0]]
""")
    out = tmp_path / "out"
    summary = run_inline(path, out)
    assert summary["runs"] == 4 and summary["errors"] == 2
    rows = json.loads((out / "runs.json").read_text())
    bad = [r for r in rows if r["terrain.friction"] == 0.3]
    assert all(r["status"] == "error" and r["success"] is None
               and "contact solver diverged" in r["error"] for r in bad)
    good = {tuple(r["push.force_n"]): r for r in rows
            if r["terrain.friction"] == 0.8}
    assert good[(100.0, 0.0, 0.0)]["success"] is True
    assert good[(200.0, 0.0, 0.0)]["success"] is False
    assert good[(100.0, 0.0, 0.0)]["fell"] is False
    # Scalars only: the list-valued "steps" metric is not a column.
    assert "steps" not in good[(100.0, 0.0, 0.0)]
    cells = {(c["params"]["terrain.friction"],
              c["params"]["push.force_n"][0]): c for c in summary["cells"]}
    assert cells[(0.3, 100.0)]["errors"] == 1
    assert cells[(0.3, 100.0)]["success_rate"] is None
    assert cells[(0.8, 100.0)]["success_rate"] == 1.0
    md = (out / "summary.md").read_text()
    assert "| 0.3 | [100, 0, 0] | 0 | 0 | - | [-, -] | 1 |" in md
    assert (out / "success_rate.png").exists()
    with open(out / "runs.csv") as f:
        text = f.read()
    assert "contact solver diverged" in text
    # Again: the runs that raised are kept (the same input raises
    # again), unless asked to retry them.
    CALLS.clear()
    run_inline(path, out)
    assert CALLS == []
    mut.run_sweep(path, out, executor=mut.InlineExecutor(counting_run),
                  progress=False, retry_errors=True)
    assert sorted(CALLS) == sorted(r["run_id"] for r in bad)


def test_crashed_and_hung_processes_are_recorded(tmp_path):
    # The timeout must leave the good run (a spawned process that imports
    # the package) time to finish on a loaded machine: at 5 s it once
    # timed out under a load of 6 on 2 cores.
    path = stand_sweep(tmp_path, """\
run_timeout_s: 20
axes:
  terrain.friction: [0.2, 0.1, 0.05, 0.8]
""")
    out = tmp_path / "out"
    ex = mut.ProcessExecutor(2, mut.RunStore(out).dir, fake_run)
    summary = mut.run_sweep(path, out, executor=ex, progress=False)
    rows = {r["terrain.friction"]: r for r in
            json.loads((out / "runs.json").read_text())}
    assert rows[0.2]["error"] == "the run's process exited with code 3"
    assert rows[0.1]["error"] == "the run's process was killed by SIGKILL"
    assert rows[0.05]["error"] == "timed out after 20 s (run_timeout_s)"
    assert rows[0.8]["status"] == "ok" and rows[0.8]["success"] is True
    assert summary["errors"] == 3
    assert rows[0.2]["error_kind"] == rows[0.1]["error_kind"] == "crash"
    assert rows[0.05]["error_kind"] == "timeout"
    assert not list(out.glob("runs/.*"))      # no result files left
    # Crashes and timeouts may come from the machine: run them again.
    CALLS.clear()
    summary = mut.run_sweep(path, out, progress=False,
                            executor=mut.InlineExecutor(counting_run))
    assert sorted(CALLS) == sorted(rows[mu]["run_id"]
                                   for mu in (0.2, 0.1, 0.05))
    assert summary["errors"] == 0


def counting_run(spec):
    """Stands, whatever the settings; counts its calls."""
    CALLS.append(spec["id"])
    return {"fell": False}


def interrupting_run(spec):
    if len(CALLS) == 3:
        raise KeyboardInterrupt
    return fake_run(spec)


def test_an_interrupted_sweep_resumes_without_redoing_runs(tmp_path):
    path = stand_sweep(tmp_path, """\
axes:
  push.force_n: [[50.0, 0.0, 0.0], [120.0, 0.0, 0.0], [180.0, 0.0, 0.0]]
random: {seed: 1, count: 2, axes: {random_seed: {integers: [0, 9]}}}
""")
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        run_inline(path, out, run_fn=interrupting_run)
    first = list(CALLS)
    assert len(first) == 3
    assert sorted(p.stem for p in (out / "runs").glob("*.json")) == \
        sorted(first)
    assert not (out / "summary.json").exists()
    CALLS.clear()
    summary = run_inline(path, out)
    assert len(CALLS) == 3 and not set(CALLS) & set(first)
    # The same summary as a sweep run in one go.
    CALLS.clear()
    fresh = run_inline(path, tmp_path / "fresh")
    assert len(CALLS) == 6
    strip = ("sweep",)
    assert {k: v for k, v in summary.items() if k not in strip} == \
        {k: v for k, v in fresh.items() if k not in strip}
    # A damaged run file is run again, the others reused.
    victim = next((out / "runs").glob("*.json"))
    victim.write_text("{not json")
    CALLS.clear()
    run_inline(path, out)
    assert CALLS == [victim.stem]


def test_report_summarizes_a_sweep_stopped_part_of_the_way(tmp_path,
                                                         capsys):
    """--report runs nothing and writes what the runs in DIR give: a grid
    cell counts only its finished runs; a bisection cut short is
    ``unfinished`` with its bracket so far, and its limit is a lower
    bound of the full sweep's."""
    from thor_drake.cli import main

    grid = stand_sweep(tmp_path, """\
axes:
  push.force_n: [[50.0, 0.0, 0.0], [180.0, 0.0, 0.0]]
random: {seed: 1, count: 2, axes: {random_seed: {integers: [0, 9]}}}
""")
    out = tmp_path / "grid"
    with pytest.raises(KeyboardInterrupt):
        run_inline(grid, out, run_fn=interrupting_run)     # 3 of 4 runs
    CALLS.clear()
    assert main(["sweep", str(grid), "--out", str(out), "--report",
                 "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert CALLS == []
    assert summary["runs"] == 3
    assert sorted(c["runs"] for c in summary["cells"]) == [1, 2]
    assert (out / "summary.json").exists() and (out / "runs.csv").exists()
    # A bisection: drop the last probes of every case.
    path = bisect_sweep(tmp_path, directions=DIRECTIONS[:2])
    full = run_inline(path, tmp_path / "full")
    runs = sorted((tmp_path / "full" / "runs").glob("*.json"),
                  key=lambda p: p.stat().st_mtime)
    for victim in runs[-4:]:
        victim.unlink()
    CALLS.clear()
    assert main(["sweep", str(path), "--out", str(tmp_path / "full"),
                 "--report", "--json"]) == 0
    part = json.loads(capsys.readouterr().out)
    assert CALLS == []
    for a, b in zip(part["cases"], full["cases"]):
        assert a["status"] in ("unfinished", "bracketed")
        assert a["limit"] <= b["limit"]
    assert any(c["status"] == "unfinished" for c in part["cases"])
    assert main(["sweep", str(path), "--out", str(tmp_path / "none"),
                 "--report"]) == 2
    assert "holds no runs/" in capsys.readouterr().err


def test_run_ids_hash_the_scenario_text_and_duration(tmp_path):
    (tmp_path / "s.yaml").write_text(STAND.read_text())
    body = ("scenario: s.yaml\nduration_s: {d}\nfixed:\n"
            "  metrics.settle_time_s: 0.1\n")
    a = mut.plan_sweep(write_sweep(tmp_path, body.format(d=0.3)))
    b = mut.plan_sweep(write_sweep(tmp_path, body.format(d=0.4)))
    ida = a.run_spec(a.cases[0].overrides)["id"]
    assert ida != b.run_spec(b.cases[0].overrides)["id"]
    (tmp_path / "s.yaml").write_text(STAND.read_text() + "random_seed: 1\n")
    c = mut.plan_sweep(write_sweep(tmp_path, body.format(d=0.3)))
    assert ida != c.run_spec(c.cases[0].overrides)["id"]


# ---------------------------------------------------------------------------
# Statistics and success
# ---------------------------------------------------------------------------
def test_wilson_interval():
    # Wilson (1927) score interval, 8 of 10: [0.4902, 0.9433].
    lo, hi = mut.wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4)
    assert hi == pytest.approx(0.9433, abs=1e-4)
    lo, hi = mut.wilson_interval(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.1611, abs=1e-4)
    lo, hi = mut.wilson_interval(20, 20)
    assert hi == 1.0 and lo == pytest.approx(0.8389, abs=1e-4)
    assert all(math.isnan(x) for x in mut.wilson_interval(0, 0))
    # Exact ends at 0 and n successes (10 of 10 used to give
    # 0.9999999999999999, 0 of 3 a lower end of 5.6e-17), and the
    # interval always holds the observed rate.
    for n in range(1, 60):
        assert mut.wilson_interval(n, n)[1] == 1.0
        assert mut.wilson_interval(0, n)[0] == 0.0
        for k in range(n + 1):
            lo, hi = mut.wilson_interval(k, n)
            assert lo <= k / n <= hi


def test_one_axis_plot_with_full_and_empty_cells(tmp_path):
    """A one-axis sweep whose cells are 10 of 10, 0 of 3 and not run yet
    (a report part of the way) plots its success-rate bars."""
    cells = [{"params": {"a": v}, "runs": n, "successes": k,
              "success_rate": (k / n if n else None),
              "wilson95": list(mut.wilson_interval(k, n)) if n else
              [None, None], "errors": 0}
             for v, n, k in ((0.0, 10, 10), (0.1, 3, 0), (0.2, 0, 0))]
    files = mut.write_plots({"cells": cells, "axes": ["a"],
                             "success": "not_fell", "cases": None},
                            tmp_path)
    assert [Path(f).name for f in files] == ["success_rate.png"]


def test_success_criteria():
    def rec(**m):
        return {"status": "ok", "metrics": m}

    assert mut.succeeded(rec(fell=False), "not_fell") is True
    assert mut.succeeded(rec(fell=True), "not_fell") is False
    assert mut.succeeded({"status": "error", "metrics": None},
                         "not_fell") is None
    walk = dict(fell=False, steps_planned=9)
    assert mut.succeeded(rec(**walk, steps_completed=9), "walk_completed")
    assert not mut.succeeded(rec(**walk, steps_completed=8),
                             "walk_completed")
    push = dict(fell=False, dcm_recovered=True)
    assert mut.succeeded(rec(**push, dcm_recovery_time_s=1.9),
                         "push_recovered")
    assert not mut.succeeded(rec(**push, dcm_recovery_time_s=2.1),
                             "push_recovered")
    # "walking": a run cut short of the plan (18 s of a 35 s walk).
    landed = [{"planned_touchdown_s": t, "touchdown_s": t - 0.05}
              for t in (4.5, 8.0, 11.5, 15.0)]
    on = dict(fell=False, sim_time_s=18.0, walk_mode_final="single")
    assert mut.succeeded(rec(**on, steps=landed), "walking")
    # Still swinging a step due after the end (and one due 0.3 s before
    # it: within the margin) is fine; a missed touchdown, the safe mode
    # or a fall is not.
    late = {"planned_touchdown_s": 17.7, "touchdown_s": None}
    assert mut.succeeded(rec(**on, steps=landed + [late]), "walking")
    missed = dict(late, planned_touchdown_s=15.0)
    assert not mut.succeeded(rec(**on, steps=landed[:3] + [missed]),
                             "walking")
    assert not mut.succeeded(rec(**dict(on, walk_mode_final="safe"),
                                 steps=landed), "walking")
    assert not mut.succeeded(rec(**dict(on, fell=True), steps=landed),
                             "walking")
    assert not mut.succeeded(rec(fell=False, walk_mode_final="single"),
                             "walking")


def test_auto_success_is_walk_completed_for_a_walk(tmp_path):
    plan = mut.plan_sweep(write_sweep(tmp_path, f"scenario: {WALK}\n"
                                      "duration_s: 0\n"))
    assert plan.success == "walk_completed"
    plan = mut.plan_sweep(write_sweep(tmp_path, f"scenario: "
                                      f"{STAND_DOUBLE}\nduration_s: 0\n"))
    assert plan.success == "not_fell"


# ---------------------------------------------------------------------------
# Pushes at a gait phase (push.swing_step, push.swing_fraction)
# ---------------------------------------------------------------------------
def _walk_phases(scenario):
    """The walk's single-support phases in scenario time: the plan's own
    schedule (FootstepPlan.phases) shifted by start_time_s."""
    from thor_drake.planning.footsteps import FootstepPlan

    beh = scenario.controller.behavior
    plan = FootstepPlan.load(beh.plan)
    return [(beh.start_time_s + p.t_start, beh.start_time_s + p.t_end)
            for p in plan.phases() if p.kind == "single"]


def test_a_push_at_a_swing_fraction_starts_at_that_phase():
    from thor_drake.scenario import load_scenario

    s = load_scenario(WALK, overrides=["push.swing_step=2",
                                       "push.swing_fraction=0.45",
                                       "push.time_s=99"])
    lift, touchdown = _walk_phases(s)[2]
    assert lift == pytest.approx(1.0 + 2 * 3.5 + 1.3125, abs=1e-12)
    assert s.push.time_s == pytest.approx(
        lift + 0.45 * (touchdown - lift), abs=1e-12)
    for k, frac in ((0, 0.0), (8, 1.0), (5, 0.2)):
        s = load_scenario(WALK, overrides=[f"push.swing_step={k}",
                                           f"push.swing_fraction={frac}"])
        lift, touchdown = _walk_phases(s)[k]
        assert s.push.time_s == pytest.approx(
            lift + frac * (touchdown - lift), abs=1e-12)
    # Without the two keys the push stays at push.time_s.
    s = load_scenario(WALK, overrides=["push.time_s=4.5"])
    assert s.push.time_s == 4.5


def test_a_plan_with_a_pause_keeps_the_behaviours_schedule(tmp_path):
    """A step with a later start_s: the behaviour re-times each step from
    the previous touchdown (sub_plan), so the resolved time follows the
    steps back to back, as the behaviour walks them."""
    from thor_drake.scenario import load_scenario

    steps = [("left", 0.25, 0.8, 0.2, None), ("right", 0.5, 0.9, 0.3, 1.3),
             ("left", 0.75, 0.8, 0.2, None)]
    text = ("initial:\n  left_foot: [0.0, 0.095, 0.0, 0.0]\n"
            "  right_foot: [0.0, -0.095, 0.0, 0.0]\ncom_height_m: 0.8\n"
            "single_support_com_height_m: 0.8\nsteps:\n")
    for foot, x, dur, ds, start in steps:
        y = 0.095 if foot == "left" else -0.095
        text += (f"  - {{foot: {foot}, pose: [{x}, {y}, 0.0, 0.0], "
                 f"duration_s: {dur}, double_support_s: {ds}"
                 + (f", start_s: {start}" if start else "") + "}\n")
    (tmp_path / "plan.yaml").write_text(text)
    s = load_scenario(WALK, overrides=[
        f"controller.behavior.plan={tmp_path / 'plan.yaml'}",
        "push.swing_step=1", "push.swing_fraction=0.5"])
    # The plan's own schedule has step 1 lift off at 1.3 + 0.3 (0.5 s
    # later than back to back); the behaviour lifts it off 0.3 s after
    # step 0's touchdown at 0.8.
    lift = s.controller.behavior.start_time_s + 0.8 + 0.3
    assert _walk_phases(s)[1][0] == pytest.approx(lift + 0.5)
    assert s.push.time_s == pytest.approx(lift + 0.5 * 0.6, abs=1e-12)


@pytest.mark.parametrize("overrides, key", [
    (["push.swing_step=9", "push.swing_fraction=0.5"], "push.swing_step"),
    (["push.swing_step=-1", "push.swing_fraction=0.5"], "push.swing_step"),
    (["push.swing_step=2", "push.swing_fraction=1.5"],
     "push.swing_fraction"),
    (["push.swing_step=2", "push.swing_fraction=-0.1"],
     "push.swing_fraction"),
    (["push.swing_step=2", "push.swing_fraction=.nan"],
     "push.swing_fraction"),
    (["push.swing_step=2"], "push.swing_step needs push.swing_fraction"),
    (["push.swing_fraction=0.2"],
     "push.swing_fraction needs push.swing_step"),
])
def test_bad_swing_phases_are_input_errors_naming_the_key(overrides, key):
    from thor_drake.scenario import load_scenario

    with pytest.raises(ThorInputError, match=key.replace(".", r"\.")):
        load_scenario(WALK, overrides=overrides)


def test_a_swing_phase_needs_a_walk(capsys):
    from thor_drake.scenario import load_scenario

    with pytest.raises(ThorInputError, match=r"push\.swing_step needs "
                       r"controller: !WholeBodyQp with behavior: !Walk"):
        load_scenario(STAND_DOUBLE, overrides=["push.swing_step=0",
                                               "push.swing_fraction=0.5"])
    code = cli.main(["run", str(STAND), "--set", "push.swing_step=0",
                     "--set", "push.swing_fraction=0.5"])
    err = capsys.readouterr().err
    assert code == cli.EXIT_INPUT_ERROR
    assert err.startswith("thor-drake: error: ") and "!Walk" in err


def test_a_sweep_over_swing_fractions_checks_the_resolved_times(tmp_path):
    path = write_sweep(tmp_path, f"scenario: {WALK}\nduration_s: 13.0\n"
                       "success: not_fell\n"
                       "fixed:\n  push.swing_step: 2\n"
                       "axes:\n  push.swing_fraction: [0.2, 0.45, 0.7]\n")
    plan = mut.plan_sweep(path)
    assert len(plan.cases) == 3
    # Step 2's swing is 9.31-11.5 s: a 10 s run ends before 0.45 of it.
    path.write_text(path.read_text().replace("duration_s: 13.0",
                                             "duration_s: 10.0"))
    with pytest.raises(ThorInputError, match=r"case push\.swing_fraction="
                       r"0\.45: push\.time_s \(10\.2969 s\) is not before "
                       "the end of the run"):
        mut.plan_sweep(path)
    # The two keys go together across sections; a bad value still fails
    # in its own section.
    path.write_text(path.read_text().replace("0.7]", "1.5]"))
    with pytest.raises(ThorInputError, match=r"axes\.push\.swing_fraction: "
                       r"push\.swing_fraction must be in \[0, 1\]"):
        mut.plan_sweep(path)


# ---------------------------------------------------------------------------
# Ray, the CLI, the shipped example, a real run
# ---------------------------------------------------------------------------
def _ray_installed():
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.skipif(_ray_installed(), reason="Ray is installed")
def test_ray_missing_is_an_input_error(tmp_path, capsys):
    path = stand_sweep(tmp_path, "axes:\n  terrain.friction: [0.8]\n")
    code = cli.main(["sweep", str(path), "--out", str(tmp_path / "o"),
                     "--ray", "local"])
    err = capsys.readouterr().err
    assert code == cli.EXIT_INPUT_ERROR
    assert "--ray needs the Ray package" in err and "[cluster]" in err


@pytest.mark.slow
@pytest.mark.skipif(not _ray_installed(), reason="Ray is not installed")
def test_ray_runs_the_same_cases(tmp_path, monkeypatch):
    # The Ray workers import fake_run from this file.
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [str(REPO / "tests"), str(REPO), os.environ.get("PYTHONPATH", "")]))
    path = stand_sweep(tmp_path, """\
axes:
  terrain.friction: [0.3, 0.8]
  push.force_n: [[100.0, 0.0, 0.0], [200.0, 0.0, 0.0]]
""")
    local = run_inline(path, tmp_path / "local")
    ex = mut.RayExecutor("local", 1, fake_run)
    remote = mut.run_sweep(path, tmp_path / "ray", executor=ex,
                           progress=False)
    assert remote["cells"] == local["cells"]
    rows = json.loads((tmp_path / "ray" / "runs.json").read_text())
    assert sum("contact solver diverged" in (r["error"] or "")
               for r in rows) == 2


def _same_metrics(a, b, where=""):
    """Equal to 1e-9 (numbers) or exactly (the rest), wall-clock keys
    aside; returns the number of numbers compared."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), where
        return sum(_same_metrics(a[k], b[k], f"{where}.{k}") for k in a
                   if "wall" not in k and "real_time" not in k)
    if isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), where
        return sum(_same_metrics(x, y, f"{where}[{i}]")
                   for i, (x, y) in enumerate(zip(a, b)))
    if isinstance(a, float) or isinstance(b, float):
        assert a == pytest.approx(b, rel=1e-9, abs=1e-9), where
        return 1
    assert a == b, where
    return 0


@pytest.mark.slow
@pytest.mark.skipif(not _ray_installed(), reason="Ray is not installed")
def test_a_real_campaign_is_the_same_in_processes_and_on_ray(
        tmp_path, monkeypatch, capsys):
    """Eight real 0.3 s runs of stand.yaml (four pushes x two
    frictions) through the CLI, once with ``--workers 2`` and once with
    ``--ray local``: the same runs, every metric the same to 1e-9 (the
    wall-clock ones aside)."""
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [str(REPO), os.environ.get("PYTHONPATH", "")]))
    path = stand_sweep(tmp_path, """\
axes:
  push.force_n: [[0.0, 0.0, 0.0], [300.0, 0.0, 0.0], [0.0, -600.0, 0.0],
                 [2000.0, 0.0, 0.0]]
  terrain.friction: [0.4, 0.9]
""")
    runs = {}
    for name, flags in (("procs", ["--workers", "2"]),
                        ("ray", ["--ray", "local", "--workers", "2"])):
        out = tmp_path / name
        assert cli.main(["sweep", str(path), "--out", str(out), "--json"]
                        + flags) == 0
        assert json.loads(capsys.readouterr().out)["errors"] == 0
        rows = json.loads((out / "runs.json").read_text())
        runs[name] = {r["run_id"]: json.loads(
            (out / "runs" / f"{r['run_id']}.json").read_text())["metrics"]
            for r in rows}
    assert len(runs["procs"]) == 8 and set(runs["procs"]) == set(runs["ray"])
    fell = [m["fell"] for m in runs["procs"].values()]
    assert 0 < sum(fell) < 8             # the 2000 N push topples it
    n = sum(_same_metrics(runs["procs"][k], runs["ray"][k], k)
            for k in runs["procs"])
    assert n > 8 * 20


def test_workers_must_be_positive(tmp_path, capsys):
    path = stand_sweep(tmp_path, "axes:\n  terrain.friction: [0.8]\n")
    code = cli.main(["sweep", str(path), "--out", str(tmp_path / "o"),
                     "--workers", "0"])
    assert code == cli.EXIT_INPUT_ERROR
    assert "--workers must be an integer" in capsys.readouterr().err


@pytest.mark.parametrize("path", sorted(
    (REPO / "diagrams" / "sweeps").glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_sweeps_check(path, capsys):
    assert cli.main(["sweep", str(path), "--out", "unused", "--dry-run",
                     "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["cases"] >= 1 and not Path("unused").exists()


def test_cases_runs_part_of_a_sweep_with_the_same_run_ids(tmp_path):
    """--cases 1,3-4 runs those cases only; running the rest later into
    the same folder reuses them (the run ids do not depend on the
    selection), and the full sweep's summary counts all six."""
    path = stand_sweep(tmp_path, """\
axes:
  terrain.friction: [0.5, 0.7, 0.9]
  push.force_n: [[80.0, 0.0, 0.0], [0.0, 60.0, 0.0]]
""")
    assert mut.parse_cases("1,3-4", 6) == [1, 3, 4]
    part = mut.run_sweep(path, tmp_path / "o", progress=False,
                         executor=mut.InlineExecutor(fake_run),
                         cases=mut.parse_cases("1,3-4", 6))
    assert part["runs"] == 3 and len(CALLS) == 3
    full = run_inline(path, tmp_path / "o")
    assert full["runs"] == 6 and len(CALLS) == 6
    plan = mut.plan_sweep(path)
    ran_first = {plan.run_spec(plan.cases[i].overrides)["id"]
                 for i in (1, 3, 4)}
    assert ran_first == set(CALLS[:3])


@pytest.mark.parametrize("spec, word", [
    ("6", "outside the sweep's cases 0-5"), ("2-1", "outside"),
    ("a", "not an index"), ("1,,2", "not an index")])
def test_bad_cases_spec_names_it(spec, word):
    with pytest.raises(ThorInputError, match=word):
        mut.parse_cases(spec, 6)


def test_dry_run_lists_case_indices(tmp_path, capsys):
    path = stand_sweep(tmp_path, "axes:\n  terrain.friction: [0.5, 0.7]\n")
    assert cli.main(["sweep", str(path), "--out", "unused",
                     "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "  [0] case terrain.friction=0.5" in out
    assert "  [1] case terrain.friction=0.7" in out


def test_the_example_sweep_bisects_eight_push_directions():
    plan = mut.plan_sweep(REPO / "diagrams" / "sweeps" /
                          "stand_double_push_directions.yaml")
    assert plan.bisect.key == "push.force_n" and len(plan.cases) == 8
    angles = sorted(round(math.degrees(math.atan2(c.direction[1],
                                                  c.direction[0])))
                    for c in plan.cases)
    assert angles == [-135, -90, -45, 0, 45, 90, 135, 180]


def test_two_real_runs_end_to_end(tmp_path, capsys):
    """Two 0.3 s runs of stand.yaml in worker processes, one at a time,
    through the CLI: unpushed it stands, a 200 N s push (no balance
    control) topples it; a second call reuses both runs."""
    path = stand_sweep(tmp_path, """\
axes:
  push.force_n: [[0.0, 0.0, 0.0], [2000.0, 0.0, 0.0]]
""")
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--out", str(out), "--workers",
                     "1", "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert "sweep: 2/2 runs (0 reused, 0 errors)" in captured.err
    assert summary["runs"] == 2 and summary["errors"] == 0
    rows = list(csv.DictReader(open(out / "runs.csv")))
    assert [r["status"] for r in rows] == ["ok", "ok"]
    assert all(float(r["sim_time_s"]) == pytest.approx(0.3) for r in rows)
    assert all(float(r["total_mass_kg"]) > 50 for r in rows)
    assert [(r["fell"], r["success"]) for r in rows] == [
        ("False", "True"), ("True", "False")]
    assert rows[1]["push.force_n"] == "[2000.0, 0.0, 0.0]"
    cell = summary["cells"]
    assert [c["success_rate"] for c in cell] == [1.0, 0.0]
    assert cli.main(["sweep", str(path), "--out", str(out), "--json"]) == 0
    assert "(2 reused, 0 errors)" in capsys.readouterr().err
