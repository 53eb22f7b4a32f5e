"""``thor-drake sweep-compare BASE NEW``: two finished sweeps side by side.

The question a campaign answers is often "did my change make it better":
the same sweep run before and after a change (or with an option off and
on, as the walking push envelope with the step adjustment,
docs/robustness.md).  This reads the ``summary.json`` of both output
folders (``thor-drake sweep --out DIR``, or ``--report`` for a sweep
stopped part of the way) and matches their results:

* bisection sweeps, case by case (the same cell parameters, random-sample
  parameters and direction): both limits (as impulses when the bisected
  key is ``push.force_n``), their ratio and both bisection statuses;
* grid and random sweeps, cell by cell (the same parameters): both success
  rates with their Wilson 95 % intervals, and whether the intervals
  overlap (10 runs a cell cannot tell 9/10 from 10/10).

Results that only one folder holds are listed as missing on the other
side, not dropped.  With ``--out`` it writes ``compare.md``,
``compare.json`` and, for bisections of a push over three or more
horizontal directions, ``compare_polar.png``: one polar panel per cell,
the base limits dashed and the new ones solid.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from thor_drake.errors import ThorInputError
from thor_drake.sweep import label

#: Names of the eight horizontal directions 45 deg apart (x forward,
#: y left), for the tables.
DIRECTION_NAMES = {(1, 0): "forward", (1, 1): "forward-left",
                   (0, 1): "left", (-1, 1): "back-left",
                   (-1, 0): "backward", (-1, -1): "back-right",
                   (0, -1): "right", (1, -1): "forward-right"}


def load_summary(folder) -> dict:
    """The ``summary.json`` of a sweep output folder; ThorInputError
    naming the folder if it has none or it is not a sweep summary."""
    path = Path(folder) / "summary.json"
    if not path.is_file():
        raise ThorInputError(
            f"{folder}: no summary.json (the --out folder of a finished "
            "sweep, or run `thor-drake sweep SWEEP.yaml --out DIR --report` "
            "for one stopped part of the way)")
    try:
        summary = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ThorInputError(f"{path}: not valid JSON ({e})") from None
    if not isinstance(summary, dict) or not (
            summary.get("cases") is not None
            or summary.get("cells") is not None):
        raise ThorInputError(f"{path}: not a sweep summary (no cases or "
                             "cells)")
    return summary


def direction_name(d) -> str:
    """"forward", "left", ... for the eight horizontal directions,
    else the vector."""
    if d is None:
        return "-"
    m = max(abs(d[0]), abs(d[1]))
    if m > 0 and abs(d[2] if len(d) > 2 else 0.0) < 1e-9:
        key = (d[0] / m, d[1] / m)
        k = (round(key[0]), round(key[1]))
        if abs(key[0] - k[0]) < 1e-6 and abs(key[1] - k[1]) < 1e-6 and \
                k in DIRECTION_NAMES:
            return DIRECTION_NAMES[k]
    return "[" + ", ".join(f"{v:g}" for v in d) + "]"


def _key(params, extra=None) -> str:
    items = sorted((params or {}).items())
    if extra:
        items += sorted(extra.items())
    return json.dumps(items, sort_keys=True)


def _case_key(c) -> tuple:
    d = c.get("direction")
    if d is not None:
        m = max(abs(v) for v in d) or 1.0
        d = tuple(round(v / m, 6) for v in d)
    return (_key(c.get("params"), c.get("sample_params")), d)


def _limit(c):
    """(limit, bracket, unit) of a bisection case: impulses [N s] when the
    sweep bisected a push force (it then records the push duration)."""
    b = c.get("bracket") or [None, None]
    if "push_duration_s" in c:
        d = c["push_duration_s"]
        return (c.get("limit_impulse_ns"),
                [None if v is None else v * d for v in b], "N s")
    return c.get("limit"), b, ""


def _label(params) -> str:
    if not params:
        return "-"
    return ", ".join(f"{k}={label(v)}" for k, v in params.items())


def compare(base: dict, new: dict) -> dict:
    """The comparison of two sweep summaries (module docstring)."""
    kind = "bisect" if base.get("cases") is not None else "cells"
    other = "bisect" if new.get("cases") is not None else "cells"
    if kind != other:
        raise ThorInputError(
            "sweep-compare: one sweep is a bisection and the other is not; "
            "compare runs of the same sweep file")
    if kind == "bisect":
        kb = (base.get("bisect") or {}).get("key")
        kn = (new.get("bisect") or {}).get("key")
        if kb != kn:
            raise ThorInputError(f"sweep-compare: the sweeps bisect different "
                                 f"keys ({kb!r} and {kn!r})")
        rows = _compare_cases(base["cases"], new["cases"])
    else:
        rows = _compare_cells(base["cells"], new["cells"])
    return {"kind": kind, "base": {"sweep": base.get("sweep"),
                                   "scenario": base.get("scenario"),
                                   "fixed": base.get("fixed")},
            "new": {"sweep": new.get("sweep"),
                    "scenario": new.get("scenario"),
                    "fixed": new.get("fixed")},
            "rows": rows}


def _compare_cases(base_cases, new_cases) -> list:
    b = {_case_key(c): c for c in base_cases}
    n = {_case_key(c): c for c in new_cases}
    keys = list(b) + [k for k in n if k not in b]
    rows = []
    for k in keys:
        cb, cn = b.get(k), n.get(k)
        c = cb or cn
        lb, bb, unit = _limit(cb) if cb else (None, [None, None], "")
        ln, bn, unit_n = _limit(cn) if cn else (None, [None, None], "")
        ratio = (ln / lb if lb and ln is not None and lb > 0 else None)
        rows.append({
            "params": c.get("params") or {},
            "sample_params": c.get("sample_params") or {},
            "direction": c.get("direction"),
            "direction_name": direction_name(c.get("direction")),
            "unit": unit or unit_n,
            "base_limit": lb, "base_bracket": bb,
            "base_status": cb["status"] if cb else "missing",
            "new_limit": ln, "new_bracket": bn,
            "new_status": cn["status"] if cn else "missing",
            "ratio": ratio})
    return rows


def _compare_cells(base_cells, new_cells) -> list:
    b = {_key(c.get("params")): c for c in base_cells}
    n = {_key(c.get("params")): c for c in new_cells}
    rows = []
    for k in list(b) + [k for k in n if k not in b]:
        cb, cn = b.get(k), n.get(k)
        c = cb or cn
        row = {"params": c.get("params") or {}}
        for side, cell in (("base", cb), ("new", cn)):
            row[f"{side}_runs"] = None if cell is None else cell["runs"]
            row[f"{side}_successes"] = (None if cell is None
                                        else cell["successes"])
            row[f"{side}_rate"] = (None if cell is None
                                   else cell.get("success_rate"))
            row[f"{side}_wilson95"] = (None if cell is None
                                       else cell.get("wilson95"))
        wb, wn = row["base_wilson95"], row["new_wilson95"]
        row["intervals_overlap"] = (
            None if not wb or not wn or None in wb or None in wn
            else bool(wb[0] <= wn[1] and wn[0] <= wb[1]))
        rows.append(row)
    return rows


def _f(x, spec=".1f"):
    return "-" if x is None else format(x, spec)


def _bracket_text(b, status):
    lo, hi = b
    if status == "missing":
        return "missing"
    text = (f"{_f(lo)}-{_f(hi)}" if hi is not None else f">= {_f(lo)}")
    return text if status == "bracketed" else f"{text} ({status})"


def markdown(result: dict, base_name="base", new_name="new") -> str:
    """The comparison as markdown tables (one per cell of a bisection)."""
    lines = [f"Base: {base_name} ({result['base']['sweep']}); new: "
             f"{new_name} ({result['new']['sweep']}).", ""]
    if result["kind"] == "bisect":
        groups = {}
        for r in result["rows"]:
            groups.setdefault(_label({**r["params"], **r["sample_params"]}),
                              []).append(r)
        for label, rows in groups.items():
            unit = rows[0]["unit"]
            u = f" ({unit})" if unit else ""
            lines += [f"**{label}**", "",
                      f"| direction | {base_name}{u} | {new_name}{u} | "
                      f"{new_name} / {base_name} |", "|---|---|---|---|"]
            for r in rows:
                lines.append(
                    f"| {r['direction_name']} | "
                    f"{_bracket_text(r['base_bracket'], r['base_status'])} | "
                    f"{_bracket_text(r['new_bracket'], r['new_status'])} | "
                    f"{_f(r['ratio'], '.2f')} |")
            lines.append("")
    else:
        lines += [f"| cell | {base_name} | {new_name} | Wilson 95 % "
                  "intervals overlap |", "|---|---|---|---|"]
        for r in result["rows"]:
            def side(s):
                if r[f"{s}_runs"] is None:
                    return "missing"
                w = r[f"{s}_wilson95"] or [None, None]
                return (f"{r[f'{s}_successes']}/{r[f'{s}_runs']} "
                        f"[{_f(w[0], '.2f')}, {_f(w[1], '.2f')}]")
            ov = r["intervals_overlap"]
            lines.append(f"| {_label(r['params'])} | {side('base')} | "
                         f"{side('new')} | "
                         f"{'-' if ov is None else ('yes' if ov else 'no')} |")
        lines.append("")
    return "\n".join(lines)


def polar_figure(result: dict, path, base_name="base", new_name="new"):
    """compare_polar.png: per cell, the limits of the base (dashed) and
    the new sweep (solid) over the horizontal directions.  Returns the
    path, or None if no cell has three or more horizontal directions with
    a limit on both sides."""
    from matplotlib.figure import Figure

    from thor_drake.io import save_figure_atomic

    groups = {}
    for r in result["rows"]:
        d = r["direction"]
        if d is None or r["base_limit"] is None or r["new_limit"] is None:
            continue
        groups.setdefault(_label({**r["params"], **r["sample_params"]}),
                          []).append((math.atan2(d[1], d[0]),
                                      r["base_limit"], r["new_limit"]))
    groups = {k: sorted(v) for k, v in groups.items() if len(v) >= 3}
    if not groups:
        return None
    n = len(groups)
    fig = Figure(figsize=(4.2 * n, 4.6))
    r_max = max(max(p[1], p[2]) for v in groups.values() for p in v)
    unit = result["rows"][0]["unit"]
    for i, (label, pts) in enumerate(groups.items()):
        ax = fig.add_subplot(1, n, i + 1, projection="polar")
        th = [p[0] for p in pts] + [pts[0][0]]
        for j, style, name in ((1, "o--", base_name), (2, "o-", new_name)):
            ax.plot(th, [p[j] for p in pts] + [pts[0][j]], style,
                    label=name)
        ax.set_ylim(0, 1.05 * r_max)
        ax.set_title(label, fontsize=9)
        if i == 0:
            ax.legend(loc="lower left", fontsize=8,
                      bbox_to_anchor=(-0.15, -0.15))
    u = f" ({unit})" if unit else ""
    fig.suptitle(f"largest limit survived per direction{u}; 0 deg = "
                 "forward (+x), 90 deg = left (+y)", fontsize=9)
    fig.tight_layout()
    save_figure_atomic(fig, Path(path), dpi=100)
    return Path(path)


def compare_folders(base_dir, new_dir, out=None) -> dict:
    """Loads, compares and (with ``out``) writes compare.md, compare.json
    and compare_polar.png; returns the comparison (with ``files``)."""
    from thor_drake.io import make_output_dir, write_atomic, write_json

    result = compare(load_summary(base_dir), load_summary(new_dir))
    result["files"] = []
    if out is not None:
        out = make_output_dir(out)
        names = (Path(base_dir).name, Path(new_dir).name)
        write_atomic(out / "compare.md", markdown(result, *names))
        fig = polar_figure(result, out / "compare_polar.png", *names)
        result["files"] = [str(out / "compare.md"), str(out / "compare.json")]
        if fig is not None:
            result["files"].append(str(fig))
        write_json(out / "compare.json", result)
    return result


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep-compare", help="two finished sweeps side by side (limits "
        "or success rates)",
        description="Compare the results of two runs of a sweep (e.g. "
        "before and after a change, or an option off and on): bisection "
        "limits case by case with their ratio, or success rates cell by "
        "cell with Wilson 95 % intervals.  Reads BASE/summary.json and "
        "NEW/summary.json (docs/robustness.md).")
    p.add_argument("base", metavar="BASE_DIR")
    p.add_argument("new", metavar="NEW_DIR")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="write compare.md, compare.json and "
                   "compare_polar.png here")
    p.add_argument("--json", action="store_true",
                   help="print the comparison as JSON (default: markdown)")
    p.set_defaults(func=_main)


def _main(args) -> int:
    result = compare_folders(args.base, args.new, args.out)
    if args.json:
        json.dump(result, sys.stdout, indent=2, sort_keys=True)
        print()
    else:
        print(markdown(result, Path(args.base).name, Path(args.new).name))
    return 0
