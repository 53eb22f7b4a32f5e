"""``thor-drake joint ...``: the Sec. 2.5 leg experiments from the CLI."""

import json
import math
import sys

from thor_drake.errors import ThorInputError
from thor_drake.schema import check_plot_path, writing


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "joint", help="joint-space experiments on the fixed-base leg",
        description="Joint-space experiments of Sec. 2.5 on the fixed-base "
        "leg stand, through the SEA chain (friction, noise and quantization "
        "on).")
    sub = p.add_subparsers(dest="joint_command", metavar="EXPERIMENT")
    sub.required = True
    c = sub.add_parser("chirp", help="hip yaw-roll chirp (Fig. 2.13)")
    c.add_argument("--duration", type=float, default=6.0, metavar="S")
    c.add_argument("--mass-error", type=float, default=0.10,
                   help="controller-model leg mass error (default 0.10)")
    c.add_argument("--plot", metavar="OUT.png", default=None,
                   help="Fig. 2.13 style plot of the chirp")
    c.add_argument("--plot-velocity", metavar="OUT.png", default=None,
                   help="Fig. 2.14 style plot of the velocity estimates")
    c.add_argument("--json", action="store_true",
                   help="print the figures as JSON (the default output)")
    c.set_defaults(func=_chirp)
    i = sub.add_parser("impedance-id",
                       help="identify stiffness and damping (Fig. 2.15)")
    i.add_argument("--roll-stiffness", type=float, default=400.0)
    i.add_argument("--roll-damping", type=float, default=20.0)
    i.add_argument("--duration", type=float, default=8.0, metavar="S")
    i.add_argument("--json", action="store_true")
    i.set_defaults(func=_impedance_id)
    s = sub.add_parser("stability",
                       help="highest stable hip roll stiffness (Sec. 2.4.3)")
    s.add_argument("--damping", type=float, default=20.0)
    s.add_argument("--no-confirm", action="store_true",
                   help="skip the nonlinear confirmation runs")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=_stability)


def _positive(name, value):
    if not (math.isfinite(value) and value > 0):
        raise ThorInputError(f"{name} must be positive and finite, got "
                             f"{value}")


def _duration(name, value):
    """A simulated duration within the scenario limit (s)."""
    from thor_drake.scenario import MAX_SIMULATION_DURATION_S

    _positive(name, value)
    if value > MAX_SIMULATION_DURATION_S:
        raise ThorInputError(
            f"{name} must be <= {MAX_SIMULATION_DURATION_S:g} s, got {value}")


def _chirp(args) -> int:
    from thor_drake.actuation.leg_experiments import hip_chirp
    from thor_drake.io import check_outputs

    _duration("--duration", args.duration)
    if not -0.5 < args.mass_error < 1.0:
        raise ThorInputError(
            f"--mass-error must be in (-0.5, 1), got {args.mass_error}")
    check_outputs({"--plot": args.plot or None,
                   "--plot-velocity": args.plot_velocity or None})
    for flag, path in (("--plot", args.plot),
                       ("--plot-velocity", args.plot_velocity)):
        if path:
            check_plot_path(path, flag)
    figures, logs = hip_chirp(duration=args.duration,
                              mass_error=args.mass_error)
    if args.plot:
        from thor_drake.viz.joint_plots import plot_chirp

        with writing(args.plot):
            plot_chirp(logs, args.plot)
    if args.plot_velocity:
        from thor_drake.viz.joint_plots import plot_velocity_estimates

        with writing(args.plot_velocity):
            plot_velocity_estimates(logs, figures, args.plot_velocity)
    json.dump(figures, sys.stdout, indent=2)
    print()
    return 0


def _impedance_id(args) -> int:
    from thor_drake.actuation.leg_experiments import impedance_identification

    _positive("--roll-stiffness", args.roll_stiffness)
    _positive("--roll-damping", args.roll_damping)
    _duration("--duration", args.duration)
    out = impedance_identification(roll_stiffness=args.roll_stiffness,
                                   roll_damping=args.roll_damping,
                                   duration=args.duration)
    json.dump(out, sys.stdout, indent=2)
    print()
    return 0


def _stability(args) -> int:
    from thor_drake.actuation.leg_experiments import hip_roll_stability

    _positive("--damping", args.damping)
    json.dump(hip_roll_stability(damping=args.damping,
                                 confirm=not args.no_confirm),
              sys.stdout, indent=2)
    print()
    return 0
