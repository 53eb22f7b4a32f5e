"""Reproduces the joint-space figures of Hopkins 2014, Sec. 2.5, in simulation.

Writes to --out-dir:
  fig2_13_hip_chirp.png        hip yaw-roll chirp: setpoints, estimates,
                               feedforward vs load-cell torque, and the
                               velocity-estimate errors
  fig2_14_velocity_estimates.png  hip roll velocity, eq. 2.14 against the
                               encoder derivative, and each error split
                               into D(s) lag and sensor noise
  fig2_15_impedance.png        torque vs displacement (K run) and torque vs
                               velocity (B run) with the commanded lines
  joint_impedance_bode.png     hip roll compliance |q / tau_ext| of the
                               linearized closed loop, at the Sec. 2.5 gains
                               and near the highest stable stiffness
and prints the figures as JSON.  About a minute.
"""

import argparse
import json
import os
import sys

import numpy as np


def main(argv=None):
    parser = argparse.ArgumentParser(
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out-dir", required=True)
    args = parser.parse_args(argv)
    os.environ.setdefault("MPLBACKEND", "Agg")
    from thor_drake.errors import ThorInputError

    try:
        print(json.dumps(run(out_dir=args.out_dir), indent=2))
    except ThorInputError as e:
        print(f"leg_experiments: error: {e}", file=sys.stderr)
        return 2
    return 0


def run(*, out_dir):
    import matplotlib.pyplot as plt

    from thor_drake.actuation import impedance_analysis as ia
    from thor_drake.actuation import leg_experiments as le
    from thor_drake.analysis.frequency import frequency_response
    from thor_drake.io import make_output_dir, save_figure_atomic
    from thor_drake.viz.joint_plots import (plot_chirp,
                                            plot_velocity_estimates)

    make_output_dir(out_dir)
    figures = {}
    chirp, logs = le.hip_chirp()
    figures["fig2_13"] = chirp
    plot_chirp(logs, os.path.join(out_dir, "fig2_13_hip_chirp.png"))
    plot_velocity_estimates(
        logs, chirp, os.path.join(out_dir, "fig2_14_velocity_estimates.png"))

    # Fig. 2.15 needs the raw samples: rerun the identification runs here.
    ident = le.impedance_identification(duration=6.0)
    figures["fig2_15"] = ident
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, mode in zip(axes, ("stiffness", "damping")):
        r = ident["runs"][mode]
        for axis, name in enumerate(r["axes"]):
            k_c = r["stiffness_commanded"][axis]
            b_c = r["damping_commanded"][axis]
            k_i = r["stiffness_identified"][axis]
            b_i = r["damping_identified"][axis]
            x = np.linspace(-0.2, 0.2, 3)
            if mode == "stiffness":
                ax.plot(x, k_c * x, "--", label=f"{name} commanded {k_c:g}")
                ax.plot(x, k_i * x, label=f"identified {k_i:.1f}")
                ax.set_xlabel("displacement q_d - q (rad)")
            else:
                ax.plot(x, b_c * x, "--", label=f"{name} commanded {b_c:g}")
                ax.plot(x, b_i * x, label=f"identified {b_i:.2f}")
                ax.set_xlabel("velocity -qdot (rad/s)")
        ax.set_ylabel("joint torque (N m)")
        ax.set_title(f"{mode} run (load-cell torque regression)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure_atomic(fig, os.path.join(out_dir, "fig2_15_impedance.png"),
                       dpi=110)
    plt.close(fig)

    stability = le.hip_roll_stability(confirm=False)
    figures["stability"] = stability
    k_max = stability["hip_roll_max_stable_stiffness_nm_rad"]
    f = np.logspace(-0.5, 2.5, 400)
    fig, ax = plt.subplots(figsize=(7, 4))
    for k_roll in (400.0, 0.8 * k_max):
        k = le._gains(200.0, k_roll, le.HOLD_STIFFNESS)
        b = le._gains(10.0, 20.0, le.HOLD_DAMPING)
        model = ia.without_bookkeeping(ia.linearize_loop(
            *ia.build_impedance_loop(stiffness=k, damping=b)))
        h = frequency_response(model, f, output=le.ROLL, input=le.ROLL)
        ax.loglog(f, np.abs(h), label=f"roll K = {k_roll:.0f} N m/rad")
    ax.set_xlabel("frequency (Hz)")
    ax.set_ylabel("|q / tau_ext| (rad / N m)")
    ax.set_title("hip roll closed-loop compliance (linearized)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_figure_atomic(fig, os.path.join(out_dir,
                                         "joint_impedance_bode.png"),
                       dpi=110)
    plt.close(fig)
    return figures


if __name__ == "__main__":
    sys.exit(main())
