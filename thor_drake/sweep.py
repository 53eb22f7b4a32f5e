"""``thor-drake sweep``: batch runs of one scenario over a grid of settings.

A sweep file (YAML, :class:`Sweep`) names a scenario and the scenario keys
to vary, in the dotted form of ``thor-drake run --set``:

- ``axes``: a grid, every combination of the listed values (a "cell");
- ``fixed``: set on every run;
- ``random``: ``count`` seeded samples of other keys, the same samples in
  every cell (common random numbers, so cells compare on equal draws);
- ``bisect``: per cell and sample, the largest value of one key (along a
  direction for a list-valued key such as ``push.force_n``) for which the
  run still succeeds, by bisection.

Every run is a fresh process (spawned; ``--workers`` at once) or, with
``--ray``, a Ray task.  Each finished run is written whole as its own file
``OUT/runs/<id>.json``, where ``<id>`` hashes the scenario file's text, the
run duration and the overrides; a sweep started again with the same
``--out`` reuses every run already there, so an interrupted sweep resumes
where it stopped.  A run that raises, exits non-zero or times out is a
result with its error text, not a lost sweep.  The summary (runs.csv,
runs.json, summary.json, summary.md, plots) is rebuilt from the run files
at the end.  docs/robustness.md describes the file and the outputs.
"""

import csv
import dataclasses as dc
import hashlib
import io
import itertools
import json
import math
import os
import signal
import sys
import time
import traceback
from collections import deque
from pathlib import Path
from typing import Optional, Union

from thor_drake.errors import ThorInputError

#: A value a sweep sets: a number, a string, true/false or a list of
#: numbers (a vector such as ``push.force_n``).
AxisValue = Union[list[float], bool, int, float, str]

#: Success criteria (``success:``): "auto" is ``walk_completed`` for a
#: scenario with ``behavior: !Walk`` and ``not_fell`` otherwise.
SUCCESS_CRITERIA = ("auto", "not_fell", "walk_completed", "walking",
                    "push_recovered")
#: ``walking``: a step planned to touch down more than this before the run
#: ends must have touched down (s; a step's touchdown may come up to
#: ``late_touchdown_limit_m`` / the touchdown speed late, about 0.1 s).
WALKING_MARGIN_S = 0.5
#: ``push_recovered``: the DCM error back under 1 cm within this time of
#: the push end (s), the criterion of ``thor-drake push-sweep``.
PUSH_RECOVERY_TIME_S = 2.0
#: Most cases (grid cells x random samples x bisection directions): each
#: is checked by loading its scenario before any run (about 13 ms each).
MAX_SWEEP_CASES = 2000
#: Most runs of one bisection (both ends included): the tolerance must be
#: at least (high - low) / 2^(MAX_BISECTION_PROBES - 2).
MAX_BISECTION_PROBES = 14
#: Most worker processes or Ray tasks in flight.
MAX_WORKERS = 256
#: z of the two-sided 95 % Wilson score interval.
WILSON_Z_95 = 1.959963984540054


# ---------------------------------------------------------------------------
# The sweep file
# ---------------------------------------------------------------------------
@dc.dataclass
class RandomAxis:
    """How one key is drawn; set exactly one field.

    Attributes:
        uniform: [low, high]: a float drawn uniformly in [low, high].
        integers: [low, high]: an integer drawn uniformly in [low, high],
            both ends included (e.g. ``random_seed`` for sensor noise).
        choice: values, one drawn with equal probability.
    """
    uniform: Optional[list[float]] = None
    integers: Optional[list[int]] = None
    choice: Optional[list[AxisValue]] = None


@dc.dataclass
class RandomSamples:
    """Seeded random samples, the same in every grid cell.

    Attributes:
        seed: seed of the draws (numpy's default generator); the same seed
            gives the same samples, so the runs resume.
        count: samples per cell, in [1, MAX_SWEEP_CASES].
        axes: {dotted key: how it is drawn}.
    """
    seed: int = 0
    count: int = 1
    axes: dict[str, RandomAxis] = dc.field(default_factory=dict)


@dc.dataclass
class Bisection:
    """The largest value of ``key`` that still succeeds, per case.

    The runs: ``low`` first (if it fails, the limit is below ``low`` and
    the case stops), then ``high`` (if it succeeds, the limit is at least
    ``high``), then midpoints until the bracket is at most ``tolerance``
    wide.  The limit reported is the bracket's lower (succeeded) end.  A
    run that errors counts as a failure and is flagged.

    Attributes:
        key: the dotted scenario key, e.g. ``push.force_n``.
        low: lower end of the search, in the key's unit (or the vector's
            magnitude).
        high: upper end, above ``low``.
        tolerance: stop when the bracket is narrower (same unit), at least
            (high - low) / 2^(MAX_BISECTION_PROBES - 2).
        direction: for a list-valued key: the value is magnitude times
            this vector made unit length.
        directions: several directions, each a case of its own (give
            ``direction`` or ``directions``, not both).
        success: the criterion (default: the sweep's ``success``).
    """
    key: str = ""
    low: float = 0.0
    high: float = 1.0
    tolerance: float = 0.1
    direction: Optional[list[float]] = None
    directions: Optional[list[list[float]]] = None
    success: Optional[str] = None


@dc.dataclass
class Sweep:
    """A sweep file.

    Attributes:
        scenario: the scenario file, relative to the sweep file or
            absolute.
        duration_s: simulated time of every run (s); default the
            scenario's ``simulation_duration``.
        success: "auto", "not_fell", "walk_completed" (not fallen and
            every planned step completed), "walking" (for a run that ends
            before the plan does: not fallen, the behaviour not in its
            safe mode, and every step planned to land more than 0.5 s
            before the end landed) or "push_recovered" (not fallen
            and the DCM error back under 1 cm within 2 s of the push end).
        axes: {dotted key: [values]}: the grid.
        linked: {dotted key: [values]}: keys that vary together, the
            i-th values of every key forming one value, crossed with
            ``axes`` like one more axis (e.g. a breakaway friction and a
            kinetic one that must not exceed it).  Every list has the
            same length.
        fixed: {dotted key: value}: set on every run.
        random: seeded random samples (optional).
        bisect: a bisection per case (optional).
        run_timeout_s: wall time after which a run is stopped and
            recorded as an error (s); default none.
    """
    scenario: str = ""
    duration_s: Optional[float] = None
    success: str = "auto"
    axes: dict[str, list[AxisValue]] = dc.field(default_factory=dict)
    linked: dict[str, list[AxisValue]] = dc.field(default_factory=dict)
    fixed: dict[str, AxisValue] = dc.field(default_factory=dict)
    random: Optional[RandomSamples] = None
    bisect: Optional[Bisection] = None
    run_timeout_s: Optional[float] = None


def load_sweep(path) -> Sweep:
    """Reads and type-checks a sweep file (unknown keys are errors)."""
    from thor_drake.schema import load_typed, read_text

    return load_typed(Sweep, text=read_text(path), source=str(path))


# ---------------------------------------------------------------------------
# Cases and runs
# ---------------------------------------------------------------------------
def _clean(value):
    """JSON-ready value: -0.0 as 0.0, tuples as lists."""
    if isinstance(value, float):
        return value + 0.0
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    return value


def override_text(key, value) -> str:
    """``key=value`` for :func:`thor_drake.scenario.load_scenario` (the
    value as JSON, which is YAML)."""
    return f"{key}={json.dumps(_clean(value))}"


def label(value) -> str:
    """A short text for a value (plots, tables)."""
    if isinstance(value, list):
        return "[" + ", ".join(f"{v:g}" if isinstance(v, float) else str(v)
                               for v in value) + "]"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


@dc.dataclass
class Case:
    """One grid cell x random sample (x bisection direction).

    Attributes:
        index: position in the sweep.
        cell: index of the grid cell.
        cell_params: {key: value} of the grid axes.
        sample: index of the random sample, or None.
        sample_params: {key: value} drawn for it.
        direction: the unit bisection direction, or None.
        overrides: every {key: value} of the case but the bisected one.
        push_duration_s: the case's push duration (s), None without a
            push (turns a bisected push force into an impulse).
    """
    index: int
    cell: int
    cell_params: dict
    sample: Optional[int] = None
    sample_params: dict = dc.field(default_factory=dict)
    direction: Optional[list] = None
    overrides: dict = dc.field(default_factory=dict)
    push_duration_s: Optional[float] = None


@dc.dataclass
class Plan:
    """A loaded, checked sweep: every case, ready to run.

    Attributes:
        sweep: the sweep file's content.
        sweep_path: the sweep file.
        scenario_path: the scenario file (absolute).
        scenario_sha256: hash of its text (part of every run id).
        duration_s: simulated time of each run (s).
        success: the criterion, "auto" resolved.
        cells: the grid cells, {key: value} each.
        cases: every :class:`Case`.
        bisect: the bisection, or None.
    """
    sweep: Sweep
    sweep_path: Path
    scenario_path: Path
    scenario_sha256: str
    duration_s: float
    success: str
    cells: list
    cases: list
    bisect: Optional[Bisection] = None

    def run_spec(self, overrides: dict) -> dict:
        """The run of ``overrides``: what a worker needs, and its id."""
        items = [[k, _clean(v)] for k, v in overrides.items()]
        ident = {"scenario_sha256": self.scenario_sha256,
                 "duration_s": self.duration_s,
                 "overrides": sorted(items)}
        digest = hashlib.sha256(json.dumps(
            ident, sort_keys=True).encode()).hexdigest()[:16]
        return {"id": digest, "scenario": str(self.scenario_path),
                "duration_s": self.duration_s, "overrides": items,
                "timeout_s": self.sweep.run_timeout_s}

    def bisect_value(self, case: Case, x: float):
        if case.direction is None:
            return float(x) + 0.0
        return [float(d * x) + 0.0 for d in case.direction]

    def max_runs(self) -> int:
        """Runs the sweep needs at most (bisections at their longest)."""
        if self.bisect is None:
            return len(self.cases)
        return len(self.cases) * bisection_probes(self.bisect)


def bisection_probes(b: Bisection) -> int:
    """Most runs of one bisection: both ends, then the halvings."""
    span = b.high - b.low
    if span <= b.tolerance:
        return 2
    return 2 + math.ceil(math.log2(span / b.tolerance))


def _strip_set(message: str) -> str:
    for prefix in ("--set: ", "--set "):
        if message.startswith(prefix):
            return message[len(prefix):]
    return message


def _check_keys(sweep: Sweep, source: str):
    """The same key twice, or one key inside another, is an error."""
    keys = [("fixed", k) for k in sweep.fixed]
    keys += [("axes", k) for k in sweep.axes]
    keys += [("linked", k) for k in sweep.linked]
    if sweep.random is not None:
        keys += [("random.axes", k) for k in sweep.random.axes]
    if sweep.bisect is not None:
        keys.append(("bisect.key", sweep.bisect.key))
    for (sa, a), (sb, b) in itertools.combinations(keys, 2):
        if a == b or b.startswith(a + ".") or a.startswith(b + "."):
            raise ThorInputError(
                f"{source}: {sa} {a!r} and {sb} {b!r} set the same "
                "scenario field; set each field in one place")


def _check_section(sweep: Sweep, source: str):
    from thor_drake.schema import check_count, check_seed

    if not sweep.scenario:
        raise ThorInputError(f"{source}: scenario: the scenario file is "
                             "required")
    if sweep.success not in SUCCESS_CRITERIA:
        raise ThorInputError(
            f"{source}: success must be one of "
            f"{', '.join(SUCCESS_CRITERIA)}, got {sweep.success!r}")
    if sweep.run_timeout_s is not None and not sweep.run_timeout_s > 0:
        raise ThorInputError(f"{source}: run_timeout_s must be > 0, got "
                             f"{sweep.run_timeout_s:g}")
    for key, values in sweep.axes.items():
        if not values:
            raise ThorInputError(f"{source}: axes.{key}: needs at least "
                                 "one value")
    lengths = {key: len(values) for key, values in sweep.linked.items()}
    if lengths and (min(lengths.values()) == 0
                    or len(set(lengths.values())) > 1):
        raise ThorInputError(
            f"{source}: linked: every key needs the same number of values "
            f"(at least one), got "
            + ", ".join(f"{k}: {n}" for k, n in lengths.items()))
    r = sweep.random
    if r is not None:
        check_seed(f"{source}: random.seed", r.seed)
        check_count(f"{source}: random.count", r.count, 1, MAX_SWEEP_CASES)
        for key, ax in r.axes.items():
            where = f"{source}: random.axes.{key}"
            given = [n for n in ("uniform", "integers", "choice")
                     if getattr(ax, n) is not None]
            if len(given) != 1:
                raise ThorInputError(
                    f"{where}: give exactly one of uniform, integers, "
                    f"choice (got {', '.join(given) or 'none'})")
            spec = getattr(ax, given[0])
            if given[0] == "choice":
                if not spec:
                    raise ThorInputError(f"{where}.choice: needs a value")
            elif len(spec) != 2 or not spec[0] <= spec[1]:
                raise ThorInputError(
                    f"{where}.{given[0]}: must be [low, high] with low <= "
                    f"high, got {spec!r}")
    b = sweep.bisect
    if b is not None:
        where = f"{source}: bisect"
        if not b.key:
            raise ThorInputError(f"{where}.key: the key to bisect is "
                                 "required")
        if not b.high > b.low:
            raise ThorInputError(f"{where}: high ({b.high:g}) must be "
                                 f"above low ({b.low:g})")
        smallest = (b.high - b.low) / 2 ** (MAX_BISECTION_PROBES - 2)
        if not b.tolerance >= smallest:
            raise ThorInputError(
                f"{where}.tolerance must be >= (high - low) / "
                f"{2 ** (MAX_BISECTION_PROBES - 2)} ({smallest:g}), at "
                f"most {MAX_BISECTION_PROBES} runs per case; got "
                f"{b.tolerance:g}")
        if b.direction is not None and b.directions is not None:
            raise ThorInputError(f"{where}: give direction or directions, "
                                 "not both")
        for i, d in enumerate(_directions(b) or []):
            if not math.sqrt(sum(x * x for x in d)) > 0:
                raise ThorInputError(
                    f"{where}.directions[{i}]: a direction must not be "
                    f"zero, got {d!r}")
        if b.success is not None and b.success not in SUCCESS_CRITERIA:
            raise ThorInputError(
                f"{where}.success must be one of "
                f"{', '.join(SUCCESS_CRITERIA)}, got {b.success!r}")


def _directions(b: Bisection):
    if b.directions is not None:
        return b.directions
    if b.direction is not None:
        return [b.direction]
    return None


def _unit(d):
    n = math.sqrt(sum(x * x for x in d))
    return [float(x / n) + 0.0 for x in d]


def _samples(r: Optional[RandomSamples]) -> list:
    """The random samples: [{key: value}], seeded."""
    import numpy as np

    if r is None:
        return [None]
    rng = np.random.default_rng(r.seed)
    out = []
    for _ in range(r.count):
        sample = {}
        for key, ax in r.axes.items():
            if ax.uniform is not None:
                lo, hi = ax.uniform
                sample[key] = float(rng.uniform(lo, hi))
            elif ax.integers is not None:
                lo, hi = ax.integers
                sample[key] = int(rng.integers(lo, hi, endpoint=True))
            else:
                sample[key] = ax.choice[int(rng.integers(len(ax.choice)))]
        out.append(sample)
    return out


def _auto_success(scenario) -> str:
    behavior = getattr(scenario.controller, "behavior", None)
    return ("walk_completed" if type(behavior).__name__ == "Walk"
            else "not_fell")


def _check_success(criterion, scenario, source):
    from thor_drake.control.controller import WholeBodyQp

    behavior = getattr(scenario.controller, "behavior", None)
    if criterion in ("walk_completed", "walking") and \
            type(behavior).__name__ != "Walk":
        raise ThorInputError(f"{source}: success {criterion} needs a "
                             "scenario with behavior: !Walk")
    if criterion == "push_recovered" and (
            not isinstance(scenario.controller, WholeBodyQp)
            or scenario.push is None):
        raise ThorInputError(
            f"{source}: success push_recovered needs controller: "
            "!WholeBodyQp and a push (set push.* in the sweep)")


def plan_sweep(path) -> Plan:
    """Loads a sweep file and checks every case before any run.

    Every key and value is loaded into the scenario (as ``--set`` would),
    so a typo, a wrong type or a value out of range is an error naming the
    sweep's section and key, before any work.

    Raises:
        ThorInputError: naming the file, section, key or value at fault.
    """
    from thor_drake.metrics import check_duration
    from thor_drake.scenario import check_run_duration, load_scenario
    from thor_drake.schema import read_text

    path = Path(path)
    source = str(path)
    sweep = load_sweep(path)
    _check_section(sweep, source)
    _check_keys(sweep, source)
    scenario_path = Path(sweep.scenario)
    if not scenario_path.is_absolute():
        scenario_path = path.parent / scenario_path
    scenario_path = scenario_path.resolve()
    text = read_text(scenario_path)
    sha = hashlib.sha256(text.encode()).hexdigest()

    def load(where, overrides, context=None):
        """The scenario with ``overrides``; a section's values that
        fail alone are tried once more with ``context`` (the first
        value of every other section) under them, for keys that only go
        together (push.swing_step and push.swing_fraction)."""
        def attempt(o):
            return load_scenario(scenario_path, overrides=[
                override_text(k, v) for k, v in o.items()])
        try:
            return attempt(overrides)
        except ThorInputError as e:
            if context:
                try:
                    return attempt({**context, **overrides})
                except ThorInputError:
                    pass
            raise ThorInputError(
                f"{source}: {where}: {_strip_set(str(e))}") from None

    fixed = dict(sweep.fixed)
    context = _first_values(sweep)
    base = load("fixed", fixed, context)
    duration = (base.simulation_duration if sweep.duration_s is None
                else sweep.duration_s)
    # Each value alone first, so that the message names its section.
    for key, values in sweep.axes.items():
        for v in values:
            load(f"axes.{key}", {**fixed, key: v}, context)
    linked = _linked_values(sweep)
    for i, values in enumerate(linked):
        load(f"linked[{i}]", {**fixed, **values}, context)
    if sweep.random is not None:
        for key, ax in sweep.random.axes.items():
            for v in (ax.uniform or ax.integers or ax.choice):
                load(f"random.axes.{key}", {**fixed, key: v}, context)
    b = sweep.bisect
    directions = None
    if b is not None:
        directions = [_unit(d) for d in _directions(b)] \
            if _directions(b) else [None]
        for d in directions:
            for x in (b.low, b.high):
                value = float(x) if d is None else [v * x for v in d]
                load("bisect", {**fixed, b.key: _clean(value)}, context)
    criterion = sweep.success
    if b is not None and b.success is not None:
        criterion = b.success
    if criterion == "auto":
        criterion = _auto_success(base)

    keys = list(sweep.axes)
    cells = [{**dict(zip(keys, combo)), **group} for combo in
             itertools.product(*(sweep.axes[k] for k in keys))
             for group in (linked or [{}])]
    samples = _samples(sweep.random)
    n_cases = len(cells) * len(samples) * (len(directions) if directions
                                           else 1)
    if n_cases > MAX_SWEEP_CASES:
        raise ThorInputError(
            f"{source}: {n_cases} cases (grid cells x random.count x "
            f"bisection directions); at most {MAX_SWEEP_CASES}")
    plan = Plan(sweep=sweep, sweep_path=path, scenario_path=scenario_path,
                scenario_sha256=sha, duration_s=float(duration),
                success=criterion, cells=cells, cases=[], bisect=b)
    name = "duration_s" if sweep.duration_s is not None else \
        "simulation_duration"
    for ci, cell in enumerate(cells):
        for si, sample in enumerate(samples):
            for d in (directions or [None]):
                overrides = {**fixed, **cell, **(sample or {})}
                case = Case(index=len(plan.cases), cell=ci,
                            cell_params=cell,
                            sample=None if sample is None else si,
                            sample_params=sample or {}, direction=d,
                            overrides=overrides)
                what = _case_text(case)
                probes = [overrides]
                if b is not None:
                    probes = [{**overrides, b.key: plan.bisect_value(
                        case, x)} for x in (b.low, b.high)]
                for p in probes:
                    s = load(what, p)
                    try:
                        check_run_duration(s, duration, name=name)
                        check_duration(s, duration, name=name)
                    except ThorInputError as e:
                        raise ThorInputError(f"{source}: {e}") from None
                    touches_push = any(k == "push" or k.startswith(
                        "push.") for k in p)
                    if touches_push and s.push is not None and \
                            duration > 0 and s.push.time_s >= duration:
                        raise ThorInputError(
                            f"{source}: {what}: push.time_s "
                            f"({s.push.time_s:g} s) is not before the "
                            f"end of the run ({duration:g} s): the push "
                            "would never act")
                    _check_success(criterion, s, source)
                case.push_duration_s = (s.push.duration_s if s.push
                                        is not None else None)
                plan.cases.append(case)
    return plan


def _linked_values(sweep: Sweep) -> list:
    """The ``linked`` groups: [{key: its i-th value}], or []."""
    keys = list(sweep.linked)
    if not keys:
        return []
    return [{k: sweep.linked[k][i] for k in keys}
            for i in range(len(sweep.linked[keys[0]]))]


def _first_values(sweep: Sweep) -> dict:
    """{key: the first value it takes} over the axes, the random keys and
    the bisection (its ``low`` along its first direction)."""
    out = {k: v[0] for k, v in sweep.axes.items() if v}
    out.update({k: v[0] for k, v in sweep.linked.items() if v})
    if sweep.random is not None:
        for key, ax in sweep.random.axes.items():
            spec = ax.uniform or ax.integers or ax.choice
            if spec:
                out[key] = spec[0]
    b = sweep.bisect
    if b is not None and b.key:
        d = _directions(b)
        out[b.key] = _clean(float(b.low) if not d else
                            [v * b.low for v in _unit(d[0])])
    return out


def _case_text(case: Case) -> str:
    parts = [f"{k}={label(v)}" for k, v in case.cell_params.items()]
    if case.sample is not None:
        parts.append(f"sample {case.sample}")
    if case.direction is not None:
        parts.append(f"direction {label(case.direction)}")
    return "case " + (", ".join(parts) if parts else str(case.index))


# ---------------------------------------------------------------------------
# One run (in a worker)
# ---------------------------------------------------------------------------
def simulate(spec: dict) -> dict:
    """The real run: the scenario with the overrides; its metrics."""
    from thor_drake.run import run
    from thor_drake.scenario import load_scenario

    scenario = load_scenario(spec["scenario"], overrides=[
        override_text(k, v) for k, v in spec["overrides"]])
    return run(scenario=scenario, duration=spec["duration_s"]).metrics


def execute(spec: dict, run_fn=None) -> dict:
    """Runs ``spec``; the record, with the error text if it raised."""
    run_fn = simulate if run_fn is None else run_fn
    start = time.perf_counter()
    record = {"id": spec["id"], "overrides": spec["overrides"],
              "duration_s": spec["duration_s"],
              "scenario": spec["scenario"]}
    try:
        metrics = run_fn(spec)
        record.update(status="ok", metrics=json.loads(json.dumps(metrics)),
                      error=None)
    except Exception as e:
        record.update(status="error", metrics=None,
                      error_kind="exception",
                      error=f"{type(e).__name__}: {e}",
                      traceback=traceback.format_exc(limit=8))
    record["wall_s"] = time.perf_counter() - start
    return record


def _child(spec, run_fn, result_path):
    """Body of a worker process: run, write the record, exit 0."""
    from thor_drake.io import write_json

    os.environ.setdefault("MPLBACKEND", "Agg")
    write_json(result_path, execute(spec, run_fn))


def error_record(spec: dict, message: str, wall_s: float = 0.0, *,
                 kind: str = "crash") -> dict:
    """The record of a run that gave no result: ``kind`` "crash" (its
    process or worker died) or "timeout"."""
    return {"id": spec["id"], "overrides": spec["overrides"],
            "duration_s": spec["duration_s"], "scenario": spec["scenario"],
            "status": "error", "metrics": None, "error": message,
            "error_kind": kind, "wall_s": wall_s}


def _exit_text(code) -> str:
    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"the run's process was killed by {name}"
    return f"the run's process exited with code {code}"


# ---------------------------------------------------------------------------
# Executors: submit(spec); wait() -> [(spec, record)] finished since.
# ---------------------------------------------------------------------------
class InlineExecutor:
    """Runs each spec in this process when submitted (tests, debugging)."""

    def __init__(self, run_fn=None):
        self.run_fn, self.slots, self._done = run_fn, 1, []

    def busy(self):
        return len(self._done)

    def submit(self, spec):
        self._done.append((spec, execute(spec, self.run_fn)))

    def wait(self):
        done, self._done = self._done, []
        return done

    def close(self):
        pass


class ProcessExecutor:
    """One spawned process per run, ``workers`` at a time.

    A process that exits without its result (a crash, an abort, a kill)
    or runs past the spec's ``timeout_s`` gives an error record.
    """

    def __init__(self, workers, scratch: Path, run_fn=None):
        import multiprocessing as mp

        self.ctx = mp.get_context("spawn")
        self.slots, self.scratch, self.run_fn = workers, scratch, run_fn
        self.running = {}   # sentinel -> (process, spec, path, start)

    def busy(self):
        return len(self.running)

    def submit(self, spec):
        path = self.scratch / f".{spec['id']}.result.json"
        if path.exists():
            path.unlink()
        p = self.ctx.Process(target=_child, args=(spec, self.run_fn,
                                                  str(path)), daemon=True)
        p.start()
        self.running[p.sentinel] = (p, spec, path, time.monotonic())

    def _timeout(self):
        limits = [start + spec["timeout_s"] - time.monotonic()
                  for p, spec, _, start in self.running.values()
                  if spec.get("timeout_s")]
        return max(0.0, min(limits)) if limits else None

    def wait(self):
        from multiprocessing.connection import wait

        ready = wait(list(self.running), timeout=self._timeout())
        out = []
        now = time.monotonic()
        for key, (p, spec, path, start) in list(self.running.items()):
            timed_out = (key not in ready and spec.get("timeout_s")
                         and now - start >= spec["timeout_s"])
            if key not in ready and not timed_out:
                continue
            if timed_out:
                p.kill()
            p.join()
            del self.running[key]
            record = None
            if not timed_out and p.exitcode == 0 and path.exists():
                try:
                    record = json.loads(path.read_text())
                except (OSError, ValueError) as e:
                    record = error_record(spec, f"unreadable result: {e}",
                                          now - start)
            if path.exists():
                path.unlink()
            if record is None:
                message = (f"timed out after {spec['timeout_s']:g} s "
                           "(run_timeout_s)" if timed_out
                           else _exit_text(p.exitcode))
                record = error_record(
                    spec, message, now - start,
                    kind="timeout" if timed_out else "crash")
            out.append((spec, record))
        return out

    def close(self):
        for p, *_ in self.running.values():
            p.kill()
            p.join()
        self.running.clear()


class RayExecutor:
    """Each run a Ray task (``--ray ADDRESS``, or ``local`` for a Ray
    instance on this machine).  Every node needs thor_drake installed and
    the scenario file at the same path."""

    def __init__(self, address, workers=None, run_fn=None):
        try:
            import ray
        except ImportError:
            raise ThorInputError(
                "--ray needs the Ray package, which is not installed: "
                "pip install 'thor_drake[cluster]' (or pip install ray)"
            ) from None
        self.ray = ray
        kwargs = {"ignore_reinit_error": True, "log_to_driver": False}
        if address == "local":
            if workers:
                kwargs["num_cpus"] = workers
        else:
            kwargs["address"] = address
        try:
            ray.init(**kwargs)
        except Exception as e:   # Ray raises ConnectionError and others
            raise ThorInputError(f"--ray {address}: cannot connect: "
                                 f"{e}") from None
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.slots = workers or max(1, cpus)
        self.remote = ray.remote(num_cpus=1, max_retries=0)(execute)
        self.run_fn = run_fn
        self.running = {}   # ObjectRef -> (spec, start)

    def busy(self):
        return len(self.running)

    def submit(self, spec):
        ref = self.remote.remote(spec, self.run_fn)
        self.running[ref] = (spec, time.monotonic())

    def wait(self):
        refs = list(self.running)
        timeouts = [start + spec["timeout_s"] - time.monotonic()
                    for spec, start in self.running.values()
                    if spec.get("timeout_s")]
        timeout = max(0.0, min(timeouts)) if timeouts else None
        ready, _ = self.ray.wait(refs, num_returns=1, timeout=timeout)
        out, now = [], time.monotonic()
        for ref in refs:
            spec, start = self.running[ref]
            if ref in ready:
                try:
                    record = self.ray.get(ref)
                except Exception as e:   # task or worker died
                    record = error_record(spec, _ray_error_text(e),
                                          now - start)
            elif spec.get("timeout_s") and now - start >= spec["timeout_s"]:
                self.ray.cancel(ref, force=True)
                record = error_record(
                    spec, f"timed out after {spec['timeout_s']:g} s "
                    "(run_timeout_s)", now - start, kind="timeout")
            else:
                continue
            del self.running[ref]
            out.append((spec, record))
        return out

    def close(self):
        for ref in self.running:
            self.ray.cancel(ref, force=True)
        self.running.clear()
        self.ray.shutdown()


def _ray_error_text(e) -> str:
    """The type and the last line of a Ray error (its cause), without
    terminal colour codes."""
    import re

    text = re.sub(r"\x1b\[[0-9;]*m", "", str(e))
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return f"{type(e).__name__}: {lines[-1] if lines else ''}"


# ---------------------------------------------------------------------------
# Run files
# ---------------------------------------------------------------------------
class RunStore:
    """``OUT/runs/<id>.json``: one finished run per file, written whole."""

    def __init__(self, out: Path):
        from thor_drake.io import make_output_dir

        self.dir = make_output_dir(Path(out) / "runs")

    def path(self, ident) -> Path:
        return self.dir / f"{ident}.json"

    def load(self, ident, *, retry_errors=False) -> Optional[dict]:
        """The finished run ``ident``, or None to run it (again).

        A run that crashed or timed out is run again (the cause may have
        been the machine: an interrupt, memory); one that raised is kept
        (the same input raises again) unless ``retry_errors``.
        """
        path = self.path(ident)
        if not path.exists():
            return None
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError):
            return None          # a damaged file: run it again
        if record.get("id") != ident:
            return None
        if record.get("status") != "ok" and (
                retry_errors or record.get("error_kind") != "exception"):
            return None
        return record

    def save(self, record: dict) -> None:
        from thor_drake.io import write_json

        write_json(self.path(record["id"]), record)


# ---------------------------------------------------------------------------
# Success and cases
# ---------------------------------------------------------------------------
def succeeded(record: dict, criterion: str) -> Optional[bool]:
    """Did the run succeed?  None for a run that errored."""
    if record.get("status") != "ok":
        return None
    m = record["metrics"] or {}
    if m.get("fell") is None:
        return None
    ok = not m["fell"]
    if criterion == "walk_completed":
        ok = ok and m.get("steps_planned") is not None and \
            m.get("steps_completed") == m.get("steps_planned")
    elif criterion == "walking":
        end = m.get("sim_time_s")
        steps = m.get("steps")
        ok = ok and end is not None and steps is not None and \
            m.get("walk_mode_final") != "safe" and all(
                s.get("touchdown_s") is not None for s in steps
                if s["planned_touchdown_s"] <= end - WALKING_MARGIN_S)
    elif criterion == "push_recovered":
        t = m.get("dcm_recovery_time_s")
        ok = ok and bool(m.get("dcm_recovered")) and t is not None and \
            t <= PUSH_RECOVERY_TIME_S
    return bool(ok)


class _SingleRun:
    """A case of one run (no bisection)."""

    def __init__(self, plan: Plan, case: Case):
        self.case, self.spec = case, plan.run_spec(case.overrides)
        self.record = None

    def next_run(self):
        return None if self.record is not None else self.spec

    def feed(self, record):
        self.record = record


class _Bisect:
    """A case's bisection: low, high, then midpoints."""

    def __init__(self, plan: Plan, case: Case):
        self.plan, self.case, self.b = plan, case, plan.bisect
        self.lo = self.hi = None
        self.status = None
        self.probes = []        # [value, spec, record, success]
        self._next = self.b.low

    def _spec(self, x):
        return self.plan.run_spec({**self.case.overrides,
                                   self.b.key: self.plan.bisect_value(
                                       self.case, x)})

    def next_run(self):
        return None if self._next is None else self._spec(self._next)

    def feed(self, record):
        x = self._next
        ok = succeeded(record, self.plan.success)
        self.probes.append((x, record["id"], record, ok))
        ok = bool(ok)
        if x == self.b.low:
            if not ok:
                self.status, self.hi, self._next = "failed_low", x, None
                return
            self.lo, self._next = x, self.b.high
            return
        if x == self.b.high and self.hi is None:
            if ok:
                self.status, self.lo, self._next = "survived_high", x, None
                return
            self.hi = x
        elif ok:
            self.lo = x
        else:
            self.hi = x
        if self.hi - self.lo <= self.b.tolerance:
            self.status, self._next = "bracketed", None
        else:
            self._next = 0.5 * (self.lo + self.hi)


# ---------------------------------------------------------------------------
# Scheduling
# ---------------------------------------------------------------------------
class Progress:
    """One line on stderr: runs done, errors, elapsed, ETA."""

    def __init__(self, total, slots, stream=None, exact=True):
        self.total, self.slots, self.exact = total, slots, exact
        self.stream = sys.stderr if stream is None else stream
        self.done = self.reused = self.errors = 0
        self.walls = []
        self.start = time.monotonic()
        self.tty = getattr(self.stream, "isatty", lambda: False)()

    def update(self, record, reused=False):
        self.done += 1
        if reused:
            self.reused += 1
        else:
            self.walls.append(record.get("wall_s") or 0.0)
        if record.get("status") != "ok":
            self.errors += 1
        self.show()

    @staticmethod
    def _clock(s):
        s = int(round(s))
        return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"

    def eta_s(self):
        """Remaining runs over the throughput of the runs done here."""
        if not self.walls:
            return None
        remaining = max(0, self.total - self.done)
        return remaining * (time.monotonic() - self.start) / len(self.walls)

    def show(self, final=False):
        eta = self.eta_s()
        up_to = "" if self.exact else "at most "
        line = (f"sweep: {self.done}/{up_to}{self.total} runs"
                f" ({self.reused} reused, {self.errors} errors), elapsed "
                f"{self._clock(time.monotonic() - self.start)}")
        if not final:
            line += (", ETA " + (self._clock(eta) if eta is not None
                                 else "?"))
        end = "\n" if final or not self.tty else ""
        prefix = "\r" if self.tty else ""
        self.stream.write(prefix + line + end)
        self.stream.flush()


def execute_plan(plan: Plan, out, executor, *, progress=None,
                 retry_errors=False):
    """Runs every case of ``plan`` not already in ``out``/runs
    (:meth:`RunStore.load`).

    Returns:
        The case objects (``_SingleRun`` or ``_Bisect``), each with its
        records, in case order.
    """
    store = RunStore(out)
    tasks = [(_Bisect if plan.bisect is not None else _SingleRun)(plan, c)
             for c in plan.cases]
    waiters, pending, queued = {}, deque(), set()

    def advance(task):
        while True:
            spec = task.next_run()
            if spec is None:
                return
            record = store.load(spec["id"], retry_errors=retry_errors)
            if record is not None:
                if spec["id"] not in queued:
                    queued.add(spec["id"])
                    if progress:
                        progress.update(record, reused=True)
                task.feed(record)
                continue
            waiters.setdefault(spec["id"], []).append(task)
            if spec["id"] not in queued:
                queued.add(spec["id"])
                pending.append(spec)
            return

    try:
        for t in tasks:
            advance(t)
        while pending or executor.busy():
            while pending and executor.busy() < executor.slots:
                executor.submit(pending.popleft())
            for spec, record in executor.wait():
                store.save(record)
                if progress:
                    progress.update(record)
                for t in waiters.pop(spec["id"], []):
                    t.feed(record)
                    advance(t)
    finally:
        executor.close()
    return tasks


# ---------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------
def wilson_interval(successes: int, n: int, z: float = WILSON_Z_95):
    """The Wilson score interval of a success rate; (nan, nan) if n = 0."""
    if n == 0:
        return (math.nan, math.nan)
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # The interval always holds the observed rate; at 0 and n successes
    # its end is exactly 0 or 1 (rounding put it a few ulp off, and a
    # bar plot's error bars then came out negative).
    lo = 0.0 if successes == 0 else min(p, max(0.0, centre - half))
    hi = 1.0 if successes == n else max(p, min(1.0, centre + half))
    return (lo, hi)


def _scalar(v):
    return v is None or isinstance(v, (bool, int, float, str))


def _row(plan, case, record, kind, value=None):
    params = dict(case.overrides)
    if plan.bisect is not None:
        params[plan.bisect.key] = plan.bisect_value(case, value)
    row = {"run_id": record["id"], "case": case.index, "cell": case.cell,
           "sample": case.sample, "kind": kind}
    if plan.bisect is not None:
        row["bisect_value"] = value
        row["direction"] = case.direction
    row.update(params)
    row["status"] = record["status"]
    row["success"] = succeeded(record, plan.success)
    row["error"] = record.get("error")
    row["error_kind"] = record.get("error_kind")
    row["wall_s"] = record.get("wall_s")
    for k, v in sorted((record.get("metrics") or {}).items()):
        if _scalar(v) and k not in row:
            row[k] = v
    return row


def _nan_to_none(x):
    return None if isinstance(x, float) and math.isnan(x) else x


def summarize(plan: Plan, tasks) -> tuple:
    """(summary, rows): the summary with the cells' success rates or the
    bisection cases' limits, and one row per run."""
    rows, cells = [], []
    for ci, params in enumerate(plan.cells):
        cells.append({"cell": ci, "params": params, "runs": 0,
                      "successes": 0, "errors": 0})
    cases = []
    for t in tasks:
        c = t.case
        if isinstance(t, _SingleRun) and t.record is None:
            continue                  # not run yet (a --report of a part)
        if isinstance(t, _SingleRun):
            records = [(None, t.record)]
            kind = "random" if c.sample is not None else "grid"
        else:
            records = [(x, rec) for x, _, rec, _ in t.probes]
            kind = "bisect"
        for x, rec in records:
            rows.append(_row(plan, c, rec, kind, x))
        if isinstance(t, _SingleRun):
            cell = cells[c.cell]
            ok = succeeded(t.record, plan.success)
            if ok is None:
                cell["errors"] += 1
            else:
                cell["runs"] += 1
                cell["successes"] += int(ok)
        else:
            errors = sum(1 for *_, ok in t.probes if ok is None)
            entry = {"case": c.index, "cell": c.cell,
                     "params": c.cell_params, "sample": c.sample,
                     "sample_params": c.sample_params,
                     "direction": c.direction,
                     "status": t.status or "unfinished",
                     "limit": t.lo, "bracket": [t.lo, t.hi],
                     "probes": len(t.probes), "probe_errors": errors}
            if plan.bisect.key == "push.force_n" and \
                    c.push_duration_s is not None:
                entry["limit_impulse_ns"] = (
                    None if t.lo is None else t.lo * c.push_duration_s)
                entry["push_duration_s"] = c.push_duration_s
            cases.append(entry)
    for cell in cells:
        n, s = cell["runs"], cell["successes"]
        cell["success_rate"] = s / n if n else None
        lo, hi = wilson_interval(s, n)
        cell["wilson95"] = [_nan_to_none(lo), _nan_to_none(hi)]
    summary = {
        "sweep": str(plan.sweep_path), "scenario": str(plan.scenario_path),
        "duration_s": plan.duration_s, "success": plan.success,
        # The linked keys count as one axis, named by the first.
        "axes": list(plan.sweep.axes) + list(plan.sweep.linked)[:1],
        "linked": list(plan.sweep.linked), "fixed": plan.sweep.fixed,
        "runs": len(rows),
        "errors": sum(1 for r in rows if r["status"] != "ok"),
        "cells": cells if plan.bisect is None else None,
        "cases": cases if plan.bisect is not None else None,
    }
    if plan.bisect is not None:
        summary["bisect"] = dc.asdict(plan.bisect)
        summary["bisect"]["success"] = plan.success
    return summary, rows


def _csv_text(rows) -> str:
    columns = []
    for r in rows:
        for k in r:
            if k not in columns:
                columns.append(k)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow(["" if r.get(k) is None else
                    json.dumps(r[k]) if isinstance(r[k], (list, dict))
                    else r[k] for k in columns])
    return buf.getvalue()


def _fmt(x, spec=".2f"):
    return "-" if x is None else format(x, spec)


def summary_markdown(summary) -> str:
    lines = [f"# Sweep {summary['sweep']}", "",
             f"Scenario `{summary['scenario']}`, "
             f"{summary['duration_s']:g} s per run, success: "
             f"`{summary['success']}`; {summary['runs']} runs, "
             f"{summary['errors']} errors.", ""]
    if summary["cells"] is not None:
        cells = summary["cells"]
        axes = (list(cells[0]["params"]) if cells and cells[0]["params"]
                else ["(all runs)"])
        lines += ["| " + " | ".join(axes) + " | runs | successes | rate "
                  "| Wilson 95 % | errors |",
                  "|" + "---|" * (len(axes) + 5)]
        for c in summary["cells"]:
            vals = [label(v) for v in c["params"].values()] or ["-"]
            lo, hi = c["wilson95"]
            lines.append(
                "| " + " | ".join(vals) + f" | {c['runs']} | "
                f"{c['successes']} | {_fmt(c['success_rate'])} | "
                f"[{_fmt(lo)}, {_fmt(hi)}] | {c['errors']} |")
    else:
        b = summary["bisect"]
        lines += [f"Bisection of `{b['key']}` in [{b['low']:g}, "
                  f"{b['high']:g}], tolerance {b['tolerance']:g}.", ""]
        impulse = any("limit_impulse_ns" in c for c in summary["cases"])
        head = ["case", "cell", "sample", "direction", "limit", "bracket",
                "status", "runs", "errors"]
        if impulse:
            head.insert(5, "impulse (N s)")
        lines += ["| " + " | ".join(head) + " |",
                  "|" + "---|" * len(head)]
        for c in summary["cases"]:
            lo, hi = c["bracket"]
            cell = ", ".join(f"{k}={label(v)}" for k, v in
                             c["params"].items()) or "-"
            vals = [str(c["case"]), cell,
                    "-" if c["sample"] is None else str(c["sample"]),
                    "-" if c["direction"] is None
                    else label([round(x, 3) for x in c["direction"]]),
                    _fmt(c["limit"], "g"),
                    f"[{_fmt(lo, 'g')}, {_fmt(hi, 'g')}]", c["status"],
                    str(c["probes"]), str(c["probe_errors"])]
            if impulse:
                vals.insert(5, _fmt(c.get("limit_impulse_ns"), ".1f"))
            lines.append("| " + " | ".join(vals) + " |")
    return "\n".join(lines) + "\n"


def write_plots(summary, out: Path) -> list:
    """The plots for the summary; returns the files written."""
    from matplotlib.figure import Figure

    from thor_drake.io import save_figure_atomic

    written = []
    if summary["cells"] is not None and 1 <= len(summary["axes"]) <= 2:
        axes = summary["axes"]
        cells = summary["cells"]
        fig = Figure(figsize=(7, 5))
        ax = fig.add_subplot()
        if len(axes) == 1:
            x = list(range(len(cells)))
            rates = [c["success_rate"] or 0.0 for c in cells]
            # A cell without runs yet (a sweep reported part of the way)
            # has no rate and no interval: no bar.
            err = [[max(0.0, (c["success_rate"] or 0)
                        - (c["wilson95"][0] or 0)) for c in cells],
                   [max(0.0, (c["wilson95"][1] or 0)
                        - (c["success_rate"] or 0)) for c in cells]]
            ax.bar(x, rates, yerr=err, capsize=4, color="tab:blue")
            ax.set_xticks(x, [label(c["params"][axes[0]]) for c in cells],
                          rotation=30, ha="right")
            ax.set_xlabel(axes[0])
            ax.set_ylabel("success rate (Wilson 95 %)")
            ax.set_ylim(0, 1.05)
        else:
            a0 = _distinct([c["params"][axes[0]] for c in cells])
            a1 = _distinct([c["params"][axes[1]] for c in cells])
            import numpy as np

            grid = np.full((len(a1), len(a0)), np.nan)
            for c in cells:
                i = a1.index(c["params"][axes[1]])
                j = a0.index(c["params"][axes[0]])
                if c["success_rate"] is not None:
                    grid[i, j] = c["success_rate"]
                text = f"{c['successes']}/{c['runs']}"
                if c["errors"]:
                    text += f"\n{c['errors']} errors"
                ax.text(j, i, text, ha="center", va="center", fontsize=8)
            im = ax.imshow(grid, origin="lower", vmin=0, vmax=1,
                           cmap="RdYlGn", aspect="auto")
            fig.colorbar(im, ax=ax, label="success rate")
            ax.set_xticks(range(len(a0)), [label(v) for v in a0],
                          rotation=30, ha="right")
            ax.set_yticks(range(len(a1)), [label(v) for v in a1])
            ax.set_xlabel(axes[0])
            ax.set_ylabel(axes[1])
        ax.set_title(f"success ({summary['success']})")
        fig.tight_layout()
        path = out / "success_rate.png"
        save_figure_atomic(fig, path, dpi=100)
        written.append(path)
    if summary["cases"]:
        cases = summary["cases"]
        key = summary["bisect"]["key"]
        fig = Figure(figsize=(max(6, 0.4 * len(cases)), 4))
        ax = fig.add_subplot()
        x = list(range(len(cases)))
        lim = [c["limit"] if c["limit"] is not None else 0.0 for c in cases]
        hi = [(c["bracket"][1] if c["bracket"][1] is not None
               else c["limit"] or 0.0) - v for c, v in zip(cases, lim)]
        ax.bar(x, lim, yerr=[[0] * len(x), hi], capsize=3,
               color=["tab:red" if c["status"] != "bracketed"
                      else "tab:blue" for c in cases])
        ax.set_xlabel("case")
        ax.set_ylabel(f"largest {key} that succeeded")
        ax.set_title("bisection limit per case (bar: bracket's upper end;"
                     " red: not bracketed)", fontsize=9)
        fig.tight_layout()
        path = out / "limits.png"
        save_figure_atomic(fig, path, dpi=100)
        written.append(path)
        polar = _polar_groups(cases) if key == "push.force_n" else None
        if polar:
            fig = Figure(figsize=(6, 6))
            ax = fig.add_subplot(projection="polar")
            for name, pts in polar.items():
                pts = sorted(pts)
                th = [p[0] for p in pts] + [pts[0][0]]
                r = [p[1] for p in pts] + [pts[0][1]]
                ax.plot(th, r, "o-", label=name)
            ax.set_title("largest push impulse survived (N s) per "
                         "direction\n(0 deg = forward +x, 90 deg = left "
                         "+y)", fontsize=9)
            if 1 < len(polar) <= 8:
                ax.legend(loc="lower left", fontsize=7,
                          bbox_to_anchor=(-0.1, -0.12))
            fig.tight_layout()
            path = out / "limits_polar.png"
            save_figure_atomic(fig, path, dpi=100)
            written.append(path)
    return written


def _distinct(values):
    out = []
    for v in values:
        if v not in out:
            out.append(v)
    return out


def _polar_groups(cases):
    """{group label: [(angle rad, impulse N s)]} for three or more
    horizontal directions; None otherwise."""
    groups = {}
    for c in cases:
        d = c["direction"]
        if d is None or c.get("limit_impulse_ns") is None:
            continue
        name = ", ".join(f"{k}={label(v)}" for k, v in c["params"].items())
        if c["sample"] is not None:
            name = (name + ", " if name else "") + f"sample {c['sample']}"
        groups.setdefault(name or "limit", []).append(
            (math.atan2(d[1], d[0]), c["limit_impulse_ns"]))
    groups = {k: v for k, v in groups.items() if len(v) >= 3}
    return groups or None


def write_results(plan: Plan, tasks, out) -> dict:
    """Writes runs.csv, runs.json, summary.json, summary.md and plots."""
    from thor_drake.io import write_atomic, write_json

    out = Path(out)
    summary, rows = summarize(plan, tasks)
    summary["plots"] = [p.name for p in write_plots(summary, out)]
    write_atomic(out / "runs.csv", _csv_text(rows))
    write_json(out / "runs.json", rows)
    write_json(out / "summary.json", summary)
    write_atomic(out / "summary.md", summary_markdown(summary))
    return summary


def report_sweep(path, out) -> dict:
    """Writes the results of the runs already in ``out``/runs and runs
    nothing (``--report``): a sweep stopped part of the way.  Runs not yet
    made count nowhere; a bisection not yet bracketed has the status
    ``unfinished`` and its bracket so far (its limit is the largest
    success so far, a lower bound)."""
    plan = plan_sweep(path)
    out = Path(out)
    if not (out / "runs").is_dir():
        raise ThorInputError(f"--report: {out} holds no runs/ folder (run "
                             "the sweep first)")
    store = RunStore(out)
    tasks = [(_Bisect if plan.bisect is not None else _SingleRun)(plan, c)
             for c in plan.cases]
    for t in tasks:
        while True:
            spec = t.next_run()
            record = None if spec is None else store.load(spec["id"])
            if record is None:
                break
            t.feed(record)
    return write_results(plan, tasks, out)


def parse_cases(spec: str, n: int) -> list:
    """Case indices from ``spec``: comma-separated indices and inclusive
    ranges (``"57,60-79"``), each in [0, n); sorted, without repeats.

    Raises:
        ThorInputError: a malformed item or an index out of range.
    """
    out = set()
    for item in spec.split(","):
        item = item.strip()
        lo, sep, hi = item.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise ThorInputError(
                f"--cases: {item!r} is not an index or a range like "
                "60-79") from None
        if not (0 <= a <= b < n):
            raise ThorInputError(
                f"--cases: {item!r} is outside the sweep's cases 0-{n - 1} "
                "(--dry-run lists them)")
        out.update(range(a, b + 1))
    return sorted(out)


def run_sweep(path, out, *, workers=None, ray=None, executor=None,
              run_fn=None, progress=True, retry_errors=False,
              cases=None) -> dict:
    """Plans, runs (resuming from ``out``) and summarizes a sweep.

    Args:
        path: the sweep file.
        out: the output folder (created if missing; reused runs in
            ``out``/runs are not run again).
        workers: processes (or Ray tasks) at once; default the core count.
        ray: a Ray address, or "local"; default: local processes.
        executor: an executor object instead (tests).
        run_fn: the function that runs one spec (default
            :func:`simulate`); must be importable by the workers.
        progress: print the progress line on stderr.
        retry_errors: run again the runs in ``out`` that raised (those
            that crashed or timed out are always run again).
        cases: run only these case indices (:func:`parse_cases`); the
            summary then counts only their runs.

    Returns:
        The summary (also in ``out``/summary.json).
    """
    from thor_drake.io import make_output_dir, write_atomic

    plan = plan_sweep(path)
    if cases is not None:
        plan.cases = [plan.cases[i] for i in cases]
    out = make_output_dir(out)
    store = RunStore(out)
    write_atomic(out / "sweep.yaml", Path(path).read_text())
    if executor is None:
        if ray is not None:
            executor = RayExecutor(ray, workers, run_fn)
        else:
            executor = ProcessExecutor(workers or os.cpu_count() or 1,
                                       store.dir, run_fn)
    bar = Progress(plan.max_runs(), executor.slots,
                   exact=plan.bisect is None) if progress else None
    tasks = execute_plan(plan, out, executor, progress=bar,
                         retry_errors=retry_errors)
    if bar:
        bar.total = bar.done
        bar.show(final=True)
    return write_results(plan, tasks, out)


# ---------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------
def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "sweep", help="batch runs of a scenario over a grid, random "
        "samples or a bisection (docs/robustness.md)",
        description="Run a sweep file: a scenario over a grid of settings, "
        "seeded random samples and/or a bisection of a limit, one process "
        "per run. Each finished run is kept in OUT/runs/, so the same "
        "command resumes an interrupted sweep. Writes runs.csv, runs.json, "
        "summary.json, summary.md and plots to OUT (docs/robustness.md).")
    p.add_argument("sweep", metavar="SWEEP.yaml")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output folder (created; reused to resume)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="runs at once (default: the number of cores)")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run the cases as Ray tasks on this cluster "
                   "address, or 'local' (needs the cluster extra)")
    p.add_argument("--retry-errors", action="store_true",
                   help="run again the runs in DIR that raised an error "
                   "(runs that crashed or timed out always run again)")
    p.add_argument("--cases", default=None, metavar="SPEC",
                   help="run only these cases, by the indices --dry-run "
                   "lists: e.g. 57,60-79 (the rest are neither run nor "
                   "counted)")
    p.add_argument("--dry-run", action="store_true",
                   help="check the sweep and list its cases; run nothing")
    p.add_argument("--report", action="store_true",
                   help="write the results of the runs already in DIR "
                   "(a sweep stopped part of the way); run nothing")
    p.add_argument("--json", action="store_true",
                   help="print summary.json (default: summary.md)")
    p.set_defaults(func=_sweep)


def _sweep(args) -> int:
    from thor_drake.schema import check_count

    if args.workers is not None:
        check_count("--workers", args.workers, 1, MAX_WORKERS)
    if args.dry_run:
        plan = plan_sweep(args.sweep)
        info = {"cases": len(plan.cases), "max_runs": plan.max_runs(),
                "duration_s": plan.duration_s, "success": plan.success,
                "scenario": str(plan.scenario_path)}
        if args.json:
            json.dump(info, sys.stdout, indent=2, sort_keys=True)
            print()
        else:
            print(f"{info['cases']} cases, at most {info['max_runs']} runs "
                  f"of {info['duration_s']:g} s ({info['scenario']})")
            for c in plan.cases:
                print(f"  [{c.index}] " + _case_text(c))
        return 0
    cases = None
    if args.cases is not None:
        if args.report:
            raise ThorInputError("--cases runs part of a sweep; --report "
                                 "reports every run in DIR: give one")
        cases = parse_cases(args.cases, len(plan_sweep(args.sweep).cases))
    try:
        summary = (report_sweep(args.sweep, args.out) if args.report else
                   run_sweep(args.sweep, args.out, workers=args.workers,
                             ray=args.ray, retry_errors=args.retry_errors,
                             cases=cases))
    except KeyboardInterrupt:
        print(f"thor-drake: sweep interrupted; the finished runs are in "
              f"{Path(args.out) / 'runs'}, and the same command resumes",
              file=sys.stderr)
        raise
    if args.json:
        json.dump(summary, sys.stdout, indent=2, sort_keys=True)
        print()
    else:
        sys.stdout.write(summary_markdown(summary))
    return 0
