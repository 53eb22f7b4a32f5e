"""``thor-drake bench NAME --json``: performance figures as JSON.

Timings are never asserted in tests.  Each benchmark measures a reference in
the same run (for example Drake's ZmpPlanner next to our DCM planner, or the
``quadprog`` package next to the whole-body QP) and reports the ratio, so the
figures mean something on any machine.

Each benchmark module exposes ``add_bench_parser(subparsers)`` and sets
``func`` on its parser; list it in ``BENCH_MODULES``.
"""

import importlib

BENCH_MODULES = [
    "thor_drake.planning.commands",
    "thor_drake.control.commands",
]


def add_parser(subparsers) -> None:
    parser = subparsers.add_parser(
        "bench", help="performance benchmarks (JSON figures with a reference)")
    sub = parser.add_subparsers(dest="bench", metavar="NAME")
    sub.required = True
    for name in BENCH_MODULES:
        importlib.import_module(name).add_bench_parser(sub)
