"""Same-process A/B timing of two source trees of the package.

Builds a scenario's stack from tree A and from tree B, in one process, and
times ``AdvanceTo`` of each in interleaved pairs (A, B, A, B, ...), each run
on a freshly built diagram; the bare plant (``thor-drake bench sim``'s
reference) is timed in the same rounds.  Printed: the median of the per-pair
ratios B / A and of stack / plant for each tree, so that a changing machine
load cancels in every figure.  Each tree's modules are swapped into
``sys.modules`` before each of its builds and runs (callbacks import lazily).

Usage:
    python examples/speed_ab.py --a OLD_TREE --b NEW_TREE \\
        diagrams/stand_double.yaml [--set key=value ...] [--duration S]
        [--pairs N]

OLD_TREE is a checkout of the earlier commit (e.g. ``git archive REV | tar
-x -C OLD_TREE``); both trees need this package at the top level.
"""

import argparse
import json
import sys
import time

import numpy as np


def _load_tree(path):
    """Imports the package from ``path``; returns its modules."""
    for name in [m for m in sys.modules if m.split(".")[0] == "thor_drake"]:
        del sys.modules[name]
    sys.path.insert(0, path)
    try:
        import thor_drake.bench  # noqa: F401
        import thor_drake.builder  # noqa: F401
        import thor_drake.control.controller  # noqa: F401
        import thor_drake.control.step  # noqa: F401
        import thor_drake.scenario  # noqa: F401
    finally:
        sys.path.remove(path)
    return {m: mod for m, mod in sys.modules.items()
            if m.split(".")[0] == "thor_drake"}


def _use(modules, path):
    for name in [m for m in sys.modules if m.split(".")[0] == "thor_drake"]:
        del sys.modules[name]
    sys.modules.update(modules)
    sys.path.insert(0, path)


def _done(path):
    sys.path.remove(path)
    modules = {m: mod for m, mod in sys.modules.items()
               if m.split(".")[0] == "thor_drake"}
    return modules


def _stack_wall(modules, scenario_file, overrides, duration):
    from pydrake.common import RandomGenerator
    from pydrake.systems.analysis import Simulator

    b = modules["thor_drake.builder"]
    s = modules["thor_drake.scenario"].load_scenario(
        scenario_file, overrides=overrides)
    built = b.build_diagram(s)
    sim = Simulator(built.diagram)
    ctx = sim.get_mutable_context()
    built.diagram.SetRandomContext(ctx, RandomGenerator(s.random_seed))
    b.set_initial_conditions(built, ctx)
    sim.Initialize()
    t0 = time.perf_counter()
    sim.AdvanceTo(duration)
    return time.perf_counter() - t0


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario")
    p.add_argument("--a", required=True, help="tree A (reference)")
    p.add_argument("--b", required=True, help="tree B")
    p.add_argument("--set", dest="overrides", action="append", default=[])
    p.add_argument("--duration", type=float, default=2.0)
    p.add_argument("--pairs", type=int, default=3)
    args = p.parse_args(argv)
    import logging

    logging.getLogger("drake").setLevel(logging.ERROR)
    trees = {}
    for tag, path in (("a", args.a), ("b", args.b)):
        trees[tag] = (_load_tree(path), path)
    walls = {"a": [], "b": [], "plant": []}
    for _ in range(args.pairs):
        for tag in ("a", "b"):
            modules, path = trees[tag]
            _use(modules, path)
            try:
                walls[tag].append(_stack_wall(
                    modules, args.scenario, args.overrides, args.duration))
            finally:
                trees[tag] = (_done(path), path)
        modules, path = trees["b"]
        _use(modules, path)
        try:
            s = modules["thor_drake.scenario"].load_scenario(
                args.scenario, overrides=args.overrides)
            walls["plant"].append(modules["thor_drake.bench"].plant_trial(
                s, args.duration)[0])
        finally:
            trees["b"] = (_done(path), path)
    a, b, pl = (np.array(walls[k]) for k in ("a", "b", "plant"))
    out = {
        "scenario": args.scenario, "overrides": args.overrides,
        "duration_s": args.duration, "pairs": args.pairs,
        "a_wall_s": a.tolist(), "b_wall_s": b.tolist(),
        "plant_wall_s": pl.tolist(),
        "b_over_a": float(np.median(b / a)),
        "a_overhead_ratio": float(np.median(a / pl)),
        "b_overhead_ratio": float(np.median(b / pl)),
    }
    json.dump(out, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    sys.exit(main())
