"""CLI: ``thor-drake plan random --seed N --steps K --out PLAN.yaml``.

Writes a seeded random footstep plan inside the walking envelope
(:mod:`thor_drake.planning.random_plans`), in the plan-file schema of
``dcm-plan`` and the step behaviour, e.g. to walk it with
``thor-drake run diagrams/walk_cement.yaml --set
controller.behavior.plan=PLAN.yaml``.
"""

import json
import sys


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "plan", help="make footstep plans",
        description="Footstep plan tools.")
    sub = p.add_subparsers(dest="plan_command", metavar="PLAN_COMMAND")
    sub.required = True
    r = sub.add_parser(
        "random", help="a seeded random plan inside the walking envelope",
        description="Writes a seeded random flat-ground footstep plan "
        "inside the walking envelope (stride, width, yaw per step, "
        "durations and apex in the ranges of docs/walking.md); the last "
        "step brings the feet side by side.")
    r.add_argument("--seed", type=int, required=True, help="random seed")
    r.add_argument("--steps", type=int, required=True,
                   help="number of steps (the last one closes the stance)")
    r.add_argument("--out", metavar="PLAN.yaml", required=True,
                   help="plan file to write ('-' for stdout)")
    r.set_defaults(func=_random_main)


def _random_main(args) -> int:
    from thor_drake.io import check_writable, write_atomic
    from thor_drake.planning.random_plans import plan_yaml, random_plan

    if args.out != "-":
        check_writable(args.out)
    plan = random_plan(args.seed, args.steps)
    text = plan_yaml(plan, header=(
        f"Random plan: thor-drake plan random --seed {args.seed} --steps "
        f"{args.steps}"))
    if args.out == "-":
        sys.stdout.write(text)
    else:
        write_atomic(args.out, text)
        json.dump({"out": args.out, "steps": len(plan["steps"]),
                   "seed": args.seed}, sys.stdout)
        print()
    return 0
