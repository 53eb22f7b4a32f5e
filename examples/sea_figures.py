"""Reproduces the SEA figures of Hopkins 2014 from simulation.

Writes to --out-dir:
  fig2_6_open_loop_sysid.png   H1 estimate, fitted eq. 2.16, Q_d/P_n
  fig2_8_closed_loop.png       chirp-sysid H1 (friction off/on) + Linearize
  fig2_9_step_kd.png           300 N step for K_d = 0, 0.1, 0.25 mA s/N
  fig2_11_ankle_dob.png        locked ankle pair, 25 Nm chirp, DOB off/on
and prints the figures as JSON.  About a minute with --duration 20.
"""

import argparse
import json
import math
import os
import sys

import numpy as np


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.
                                     RawDescriptionHelpFormatter)
    parser.add_argument("--out-dir", required=True)
    parser.add_argument("--duration", type=float, default=20.0,
                        help="sysid excitation length [s]")
    args = parser.parse_args(argv)
    os.environ.setdefault("MPLBACKEND", "Agg")
    from thor_drake.errors import ThorInputError

    try:
        print(json.dumps(run(out_dir=args.out_dir, duration=args.duration),
                         indent=2))
    except ThorInputError as e:
        print(f"sea_figures: error: {e}", file=sys.stderr)
        return 2
    return 0


def run(*, out_dir, duration=20.0):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import scipy.signal

    from thor_drake import io
    from thor_drake.actuation import sea, sea_diagrams as sd
    from thor_drake.analysis import frequency, sysid

    io.make_output_dir(out_dir)
    paths = {k: os.path.join(out_dir, v) for k, v in {
        "2.6": "fig2_6_open_loop_sysid.png",
        "2.8": "fig2_8_closed_loop.png",
        "2.9": "fig2_9_step_kd.png",
        "2.11": "fig2_11_ankle_dob.png"}.items()}
    for p in paths.values():
        io.check_writable(p)
    out = {}

    # Fig. 2.6 ---------------------------------------------------------
    r = sd.sysid_open_loop(sea.SeaConfig(num_actuators=1,
                                         friction_enabled=False),
                           duration=duration)
    keep = (r["f_hz"] > 0) & (r["f_hz"] <= 150)
    f = r["f_hz"][keep]
    model = sysid.second_order(f, r["dc_gain_n_per_a"], r["omega_n_hz"],
                               r["zeta"])
    ccfg = sea.SeaForceControllerConfig(num_actuators=1)
    b, a = sea.controller_filters(ccfg)["inv_plant"]
    _, inv = scipy.signal.freqz(b, a, worN=f, fs=ccfg.rate_hz)
    out["fig2_6"] = {k: r[k] for k in ("omega_n_hz", "zeta",
                                       "dc_gain_n_per_a")}
    frequency.save_bode(paths["2.6"], f, [
        ("H1 estimate F/I [N/A]", r["H"][keep], "."),
        (f"fit: {r['omega_n_hz']:.2f} Hz, zeta {r['zeta']:.3f}, "
         f"{r['dc_gain_n_per_a']:.1f} N/A", model, "-"),
        ("inverse plant Q_d/P_n [A/N]", inv, "--")],
        title="Fig. 2.6: open-loop SEA (2.5 A chirp + noise, ends locked)")

    # Fig. 2.8 ---------------------------------------------------------
    curves = []
    fig28 = {}
    for fric in (False, True):
        rc = sd.sysid_closed_loop(sea.SeaConfig(num_actuators=1,
                                                friction_enabled=fric),
                                  duration=duration)
        k = (rc["f_hz"] > 0) & (rc["f_hz"] <= 150)
        curves.append((f"chirp H1, friction {'on' if fric else 'off'}: "
                       f"{rc['bandwidth_hz']:.1f} Hz", rc["H"][k], ".",
                       rc["f_hz"][k]))
        fig28["sysid_friction_" + ("on" if fric else "off")] = {
            q: rc[q] for q in ("bandwidth_hz", "peak_db", "peak_hz")}
    bl = sea.SeaConfig(num_actuators=1).linearizable()
    d, _ = sd.make_force_loop(bl, ccfg)
    ctx = d.CreateDefaultContext()
    d.GetInputPort("force_desired").FixValue(ctx, [0.0])
    lin = frequency.linearize(d, ctx, "force_desired", "actuator_force")
    fl = np.logspace(-1, math.log10(150), 800)
    hl = frequency.frequency_response(lin, fl)
    fig28["linearize"] = frequency.summary(fl, hl)
    curves.append((f"Linearize: {fig28['linearize']['bandwidth_hz']:.1f} Hz",
                   hl, "-", fl))
    out["fig2_8"] = fig28
    frequency.save_bode(paths["2.8"], fl, curves,
                        title="Fig. 2.8: closed-loop force (100 N chirp)")

    # Fig. 2.9 ---------------------------------------------------------
    fig, ax = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    steps = {}
    for kd in (0.0, 0.1, 0.25):
        cfg = sea.SeaConfig(num_actuators=1)
        d, _ = sd.make_force_loop(cfg, sea.SeaForceControllerConfig(
            num_actuators=1, kd=kd * 1e-3))
        n = int(0.25 * cfg.rate_hz)
        res = sd.run_experiment(d, "force_desired", np.full(n, 300.0),
                                cfg.rate_hz, ["actuator_force",
                                              "current_demanded"],
                                cfg.rate_hz)
        fo, idem = res["actuator_force"][:, 0], res["current_demanded"][:, 0]
        steps[f"kd_{kd}"] = {
            "overshoot_pct": float((fo.max() - 300) / 3),
            "saturated_ms": float(np.count_nonzero(np.abs(idem) >= 10.0)
                                  / cfg.rate_hz * 1e3),
            "peak_demand_a": float(np.abs(idem).max())}
        ax[0].plot(res["t"] * 1e3, fo, label=f"K_d = {kd} mA s/N")
        ax[1].plot(res["t"] * 1e3, np.clip(idem, -10, 10))
    ax[0].axhline(300, color="k", lw=0.5)
    ax[0].set_ylabel("force [N]")
    ax[1].set_ylabel("current (limited) [A]")
    ax[1].set_xlabel("time [ms]")
    ax[0].legend()
    ax[0].set_title("Fig. 2.9: 300 N step (friction, noise, saturation on)")
    fig.tight_layout()
    io.save_figure_atomic(fig, paths["2.9"], dpi=110)
    plt.close(fig)
    out["fig2_9"] = steps

    # Fig. 2.11 --------------------------------------------------------
    from thor_drake.actuation import mechanisms

    pm = mechanisms.ParallelMechanism(mechanisms.LEFT_ANKLE_PARAMS)
    fs, T = 2000.0, 8.0
    t = np.arange(int(T * fs)) / fs
    tau = np.stack([25 * scipy.signal.chirp(t, 0, T, 1.5, phi=-90),
                    0 * t], 1)
    fig, ax = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    fig211 = {}
    for dob in (False, True):
        d, p = sd.make_locked_pair(
            pm, bank_config=sea.SeaConfig(num_actuators=2),
            controller_config=sea.SeaForceControllerConfig(
                num_actuators=2, notch_hz=340.0, dob_enabled=dob))
        res = sd.run_experiment(d, "torque_desired", tau, fs,
                                ["torque_measured", "torque_true"], 500.0,
                                setup=p["setup"])
        e = res["torque_true"] - res["u"]
        tag = "DOB" if dob else "no DOB"
        fig211["dob_on" if dob else "dob_off"] = {
            "pitch_rms_nm": float(np.sqrt(np.mean(e[:, 0] ** 2))),
            "roll_max_nm": float(np.abs(e[:, 1]).max())}
        ax[0].plot(res["t"], res["torque_measured"][:, 0], label=tag, lw=0.8)
        ax[1].plot(res["t"], res["torque_measured"][:, 1], label=tag, lw=0.8)
    ax[0].plot(res["t"], res["u"][:, 0], "k--", lw=0.8, label="desired")
    ax[0].set_ylabel("pitch torque [Nm]")
    ax[1].set_ylabel("roll torque [Nm]")
    ax[1].set_xlabel("time [s]")
    ax[0].legend(fontsize=8)
    ax[1].legend(fontsize=8)
    ax[0].set_title("Fig. 2.11: locked ankle, 25 Nm chirp 0-1.5 Hz")
    fig.tight_layout()
    io.save_figure_atomic(fig, paths["2.11"], dpi=110)
    plt.close(fig)
    out["fig2_11"] = fig211
    out["files"] = paths
    return out


if __name__ == "__main__":
    sys.exit(main())
