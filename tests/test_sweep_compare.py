"""``thor-drake sweep-compare``: two sweep summaries side by side, on
summaries written here (the shapes ``thor-drake sweep`` writes)."""

import json

import pytest

import thor_drake.sweep_compare as mut
from thor_drake.cli import main
from thor_drake.errors import ThorInputError
from thor_drake.sweep import wilson_interval

DIRS = [[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]]


def _case(i, frac, d, lo, hi, status="bracketed"):
    return {"case": i, "cell": 0, "params": {"push.swing_fraction": frac},
            "sample": None, "sample_params": {}, "direction": d,
            "status": status, "limit": lo, "bracket": [lo, hi],
            "probes": 8, "probe_errors": 0, "push_duration_s": 0.1,
            "limit_impulse_ns": None if lo is None else 0.1 * lo}


def _bisect_summary(limits, key="push.force_n", sweep="a.yaml"):
    cases = [_case(i, frac, d, lo, lo + 6.25)
             for i, (frac, d, lo) in enumerate(limits)]
    return {"sweep": sweep, "scenario": "walk.yaml", "fixed": {},
            "cells": None, "cases": cases,
            "bisect": {"key": key, "directions": DIRS}}


def _cell(frac, s, n):
    lo, hi = wilson_interval(s, n)
    return {"cell": 0, "params": {"sensors.noise_scale": frac}, "runs": n,
            "successes": s, "errors": 0, "success_rate": s / n,
            "wilson95": [lo, hi]}


def _write(tmp_path, name, summary):
    d = tmp_path / name
    d.mkdir()
    (d / "summary.json").write_text(json.dumps(summary))
    return d


def test_bisection_limits_matched_by_case_with_missing_ones_listed(
        tmp_path):
    base = _bisect_summary([(0.2, d, 100.0 + 10 * i)
                            for i, d in enumerate(DIRS)])
    # The new sweep's directions are scaled (the same direction), one
    # case is missing and one is unfinished.
    new = _bisect_summary([(0.2, [2.0, 0.0, 0.0], 250.0),
                           (0.2, [1.0, 1.0, 0.0], 110.0),
                           (0.2, [0.0, 1.0, 0.0], 60.0)])
    new["cases"][2]["status"] = "unfinished"
    r = mut.compare(base, new)
    assert r["kind"] == "bisect"
    rows = {row["direction_name"]: row for row in r["rows"]}
    assert set(rows) == {"forward", "forward-left", "left", "right"}
    assert rows["forward"]["base_limit"] == pytest.approx(10.0)
    assert rows["forward"]["new_limit"] == pytest.approx(25.0)
    assert rows["forward"]["ratio"] == pytest.approx(2.5)
    assert rows["forward"]["new_bracket"] == pytest.approx([25.0, 25.625])
    assert rows["forward-left"]["ratio"] == pytest.approx(1.0)
    assert rows["left"]["new_status"] == "unfinished"
    assert rows["right"]["new_status"] == "missing"
    assert rows["right"]["ratio"] is None
    text = mut.markdown(r)
    assert "| forward | 10.0-10.6 | 25.0-25.6 | 2.50 |" in text
    assert "| left | 12.0-12.6 | 6.0-6.6 (unfinished) | 0.50 |" in text
    assert "| right | 13.0-13.6 | missing | - |" in text


def test_folders_write_the_table_json_and_polar_figure(tmp_path):
    limits = [(f, d, 100.0 + 10 * i) for f in (0.2, 0.7)
              for i, d in enumerate(DIRS)]
    a = _write(tmp_path, "off", _bisect_summary(limits))
    b = _write(tmp_path, "on", _bisect_summary(
        [(f, d, 2 * lo) for f, d, lo in limits]))
    r = mut.compare_folders(a, b, tmp_path / "cmp")
    out = tmp_path / "cmp"
    assert (out / "compare_polar.png").stat().st_size > 1000
    assert json.loads((out / "compare.json").read_text())["rows"] == \
        json.loads(json.dumps(r["rows"]))
    md = (out / "compare.md").read_text()
    assert "**push.swing_fraction=0.2**" in md
    assert "**push.swing_fraction=0.7**" in md
    assert all(row["ratio"] == pytest.approx(2.0) for row in r["rows"])


def test_cells_compared_with_wilson_overlap(tmp_path):
    base = {"sweep": "f.yaml", "cells": [_cell(1.0, 10, 10),
                                         _cell(5.0, 10, 10)],
            "cases": None}
    new = {"sweep": "f.yaml", "cells": [_cell(1.0, 9, 10),
                                        _cell(5.0, 0, 10)],
           "cases": None}
    r = mut.compare(base, new)
    assert r["kind"] == "cells"
    one, five = r["rows"]
    assert one["intervals_overlap"] is True      # 10/10 vs 9/10
    assert five["intervals_overlap"] is False    # 10/10 vs 0/10
    assert five["new_rate"] == 0.0
    text = mut.markdown(r)
    assert "| sensors.noise_scale=5 | 10/10 [0.72, 1.00] | 0/10 " \
        "[0.00, 0.28] | no |" in text


def test_bad_input_names_the_problem(tmp_path):
    with pytest.raises(ThorInputError, match=r"nothing: no summary.json"):
        mut.load_summary(tmp_path / "nothing")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "summary.json").write_text("{not json")
    with pytest.raises(ThorInputError, match=r"not valid JSON"):
        mut.load_summary(tmp_path / "bad")
    (tmp_path / "odd").mkdir()
    (tmp_path / "odd" / "summary.json").write_text("[1, 2]")
    with pytest.raises(ThorInputError, match=r"not a sweep summary"):
        mut.load_summary(tmp_path / "odd")
    bis = _bisect_summary([(0.2, DIRS[0], 100.0)])
    grid = {"sweep": "f.yaml", "cells": [_cell(1.0, 10, 10)], "cases": None}
    with pytest.raises(ThorInputError, match=r"one sweep is a bisection"):
        mut.compare(bis, grid)
    with pytest.raises(ThorInputError, match=r"bisect different keys"):
        mut.compare(bis, _bisect_summary([(0.2, DIRS[0], 1.0)],
                                         key="push.time_s"))


def test_cli_prints_json(tmp_path, capsys):
    a = _write(tmp_path, "a", _bisect_summary([(0.2, DIRS[0], 100.0)]))
    b = _write(tmp_path, "b", _bisect_summary([(0.2, DIRS[0], 150.0)]))
    assert main(["sweep-compare", str(a), str(b), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["rows"][0]["ratio"] == pytest.approx(1.5)
    assert main(["sweep-compare", str(a), str(tmp_path / "none")]) == 2
    assert "no summary.json" in capsys.readouterr().err
