"""The walking figures' and table's own arithmetic on made-up series
(the walks themselves are in the slow walking tests)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from thor_drake.control.walk_plots import cop_error_norm, plot_cop_error

ROOT = Path(__file__).resolve().parent.parent


def _series(offset_m=0.02):
    """A 4 s walk sampled at 150 Hz (controller) and 1 kHz (state): the
    eCMP moves along x, the measured CoP trails it by ``offset_m`` in x and
    y; single support between 1 and 2 s; no load (NaN CoP) after 3.5 s."""
    t = np.arange(1, 601) / 150.0
    ts = np.arange(0, 4000) / 1000.0
    ecmp = np.vstack([0.1 * t, np.zeros_like(t), np.zeros_like(t)])
    support = np.ones((2, t.size))
    support[0, (t >= 1.0) & (t < 2.0)] = 0.0
    j = np.clip(np.searchsorted(t, ts, side="right") - 1, 0, t.size - 1)
    cop = np.vstack([ecmp[0, j] - offset_m, np.full(ts.size, offset_m)])
    cop[:, ts > 3.5] = np.nan
    return {"t": t, "t_state": ts, "ecmp": ecmp, "support": support,
            "cop_measured": cop}


def test_cop_error_norm_and_support_state():
    s = _series(0.02)
    ts, err, single = cop_error_norm(s)
    loaded = ts <= 3.5
    np.testing.assert_allclose(err[loaded], 0.02 * np.sqrt(2), atol=1e-12)
    assert np.all(np.isnan(err[~loaded]))
    # The controller's support state, held between its ticks.
    assert np.all(single[(ts >= 1.01) & (ts < 1.99)] == 1.0)
    assert np.all(single[(ts > 2.01) | (ts < 0.99)] == 0.0)


def test_plot_cop_error_writes_the_figure(tmp_path):
    path = plot_cop_error({"cement": _series(0.01), "grass": _series(0.03)},
                          tmp_path / "f" / "fig3_12.png",
                          fell={"grass": 3.0})
    assert path.stat().st_size > 5000


def _table_module():
    spec = importlib.util.spec_from_file_location(
        "walking_table", ROOT / "examples" / "walking_table.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_walking_table_cells_and_rows():
    wt = _table_module()
    m = {"steps_completed": 9, "fell_time_s": None,
         "final_position_error_m": 0.0131, "dcm_error_rms_m": 0.0032,
         "dcm_error_max_m": 0.0081, "early_touchdowns": 0,
         "late_touchdowns": 1, "real_time_factor": 0.31}
    cols = {c[0]: c for c in wt.COLUMNS}
    assert wt.cell(m, cols["steps"]) == "9"
    assert wt.cell(m, cols["fell (s)"]) == "-"
    assert wt.cell(m, cols["final error (cm)"]) == "1.3"
    assert wt.cell(m, cols["DCM error RMS / max (mm)"]) == "3.2 / 8.1"
    assert wt.cell(m, cols["early / late touchdowns"]) == "0 / 1"
    assert wt.cell(m, cols["toe-offs"]) == "-"
    text = wt.table({"a.yaml": m, "b.yaml": {"steps_completed": 2,
                                             "fell_time_s": 6.93}})
    lines = text.strip().splitlines()
    assert len(lines) == 4
    assert lines[3].startswith("| `b.yaml` | 2 | 6.9 |")
    assert all(line.count("|") == len(wt.COLUMNS) + 2 for line in lines)


def test_walking_table_names_a_missing_scenario(tmp_path, capsys):
    wt = _table_module()
    assert wt.main(["--out-dir", str(tmp_path), "nope.yaml"]) == 2
    assert "no scenario file nope.yaml" in capsys.readouterr().err
