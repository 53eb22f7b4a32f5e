"""Subcommands ``run`` and ``bench``."""

import json
import sys

DEFAULT_SCENARIO = "diagrams/stand.yaml"


def add_parser(subparsers) -> None:
    from thor_drake import bench

    p = subparsers.add_parser(
        "run", help="simulate a scenario file",
        description="Simulate a scenario (diagrams/*.yaml); print metrics "
        "JSON; optionally write a standalone Meshcat HTML recording and the "
        "metrics JSON file.  An output path of - means standard output.")
    p.add_argument("scenario", metavar="SCENARIO.yaml",
                   help="scenario file (e.g. diagrams/stand.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="dotted.key=value",
                   help="override a scenario field, type-checked "
                   "(repeatable), e.g. --set terrain.friction=0.5")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="simulated time (s); default: the scenario's")
    p.add_argument("--record", metavar="OUT.html", default=None,
                   help="write a standalone Meshcat HTML recording")
    p.add_argument("--metrics", metavar="OUT.json", default=None,
                   help="write the metrics JSON")
    p.add_argument("--graphviz", metavar="OUT.dot", default=None,
                   help="write the diagram's Graphviz description (render "
                   "with `dot -Tsvg`); written with the other outputs "
                   "after the run")
    p.add_argument("--graphviz-only", action="store_true",
                   help="write --graphviz OUT.dot as soon as the diagram is "
                   "built and exit without simulating (prints no metrics)")
    p.set_defaults(func=_run)
    bench.add_parser(subparsers)


def _run(args) -> int:
    from thor_drake.errors import ThorInputError
    from thor_drake.run import run
    from thor_drake.scenario import check_run_duration, load_scenario

    if args.duration is not None and not (args.duration >= 0):
        raise ThorInputError(f"--duration must be >= 0, got {args.duration}")
    scenario = load_scenario(args.scenario, overrides=args.overrides)
    if args.duration is not None:
        check_run_duration(scenario, args.duration, name="--duration")
    result = run(scenario=scenario, duration=args.duration,
                 record=args.record, metrics_path=args.metrics,
                 graphviz=args.graphviz, graphviz_only=args.graphviz_only)
    if result.metrics is None:
        return 0
    json.dump(result.metrics, sys.stdout, indent=2, sort_keys=True)
    print()
    return 0
