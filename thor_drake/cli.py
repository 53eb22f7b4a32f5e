"""The ``thor-drake`` command line.

``main()`` only parses arguments; each subcommand lives in its own module
that exposes ``add_parser(subparsers)`` and sets ``func`` on its parser.  The
function receives the parsed ``argparse.Namespace`` and returns an exit code.
The work itself is done by ``run_*`` functions that tests import directly.

Errors caused by user input (:class:`thor_drake.errors.ThorInputError`) are
printed as one line, ``thor-drake: error: ...``, with exit code 2 and no
traceback.
"""

import argparse
import importlib
import os
import sys

from thor_drake.errors import ThorInputError

# Each module provides add_parser(subparsers).  Order = order in --help.
COMMAND_MODULES = [
    "thor_drake.commands",
    "thor_drake.planning.commands",
    "thor_drake.planning.plan_commands",
    "thor_drake.actuation.sea_commands",
    "thor_drake.actuation.joint_commands",
    "thor_drake.control.commands",
    "thor_drake.world.probe",
    "thor_drake.sweep",
    "thor_drake.sweep_compare",
]

EXIT_INPUT_ERROR = 2


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="thor-drake",
        description="Simulate, analyse and benchmark the THOR control stack.")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    subparsers.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).add_parser(subparsers)
    return parser


def main(argv=None) -> int:
    os.environ.setdefault("MPLBACKEND", "Agg")
    parser = make_parser()
    args = parser.parse_args(argv)
    try:
        code = args.func(args)
    except ThorInputError as e:
        print(f"thor-drake: error: {e}", file=sys.stderr)
        return EXIT_INPUT_ERROR
    except OSError as e:
        # Writing an output failed after the checks (a full disk, /proc).
        where = f" {e.filename}" if e.filename else " the output"
        print(f"thor-drake: error: cannot write{where}: "
              f"{e.strerror or e}", file=sys.stderr)
        return EXIT_INPUT_ERROR
    except KeyboardInterrupt:
        print("thor-drake: interrupted", file=sys.stderr)
        return 130
    return 0 if code is None else int(code)


if __name__ == "__main__":
    sys.exit(main())
