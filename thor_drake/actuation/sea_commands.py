"""CLI: ``thor-drake sea bode`` and ``thor-drake sea sysid``.

``sea bode [--closed-loop] [--kd MA_S_PER_N] [--plot OUT.png] [--json]``
linearizes the locked-ends SEA (open loop: current -> force) or the force
loop (force_desired -> spring force) with friction, noise, quantization and
saturation off, and reports the figures.  Open loop: ``omega_n_hz``,
``zeta``, ``dc_gain_n_per_a`` (read off the linearized model's poles and
D.C. gain).  Closed loop: ``bandwidth_hz``, ``peak_db``, ``peak_hz``,
``analytic_bandwidth_hz`` (eqs. 2.16-2.19 with the same discretisation),
``continuous_bandwidth_hz`` and the loop margins.

``sea sysid [--closed-loop] [--friction] [--duration S] [--amplitude X]
[--plot OUT.png] [--json]`` runs the Sec. 2.4.1 experiment in simulation:
chirp + 150 Hz band-limited noise (2.5 A open loop / 100 N closed loop),
ends locked, load cell sampled at 400 Hz, H1 estimate.  Open loop gives
``omega_n_hz``, ``zeta``, ``dc_gain_n_per_a`` from a second-order fit;
closed loop gives ``bandwidth_hz``, ``peak_db``, ``peak_hz``.  Noise and
quantization are on; friction only with ``--friction``.
"""

from __future__ import annotations

import json
import math

import numpy as np

from thor_drake.errors import ThorInputError
from thor_drake.schema import check_plot_path, check_seed, writing


#: ``thor-drake sea --help`` text (plain: argparse prints it verbatim).
SEA_DESCRIPTION = (
    "SEA actuator figures. 'sea bode' linearizes the locked-ends SEA (open "
    "loop: current -> force) or its force loop (force_desired -> spring "
    "force) with friction, noise, quantization and saturation off, and "
    "reports omega_n_hz, zeta and dc_gain_n_per_a (open loop) or "
    "bandwidth_hz, peak_db, peak_hz, the analytic eqs. 2.16-2.19 bandwidth "
    "and the loop margins (closed loop). 'sea sysid' runs the Sec. 2.4.1 "
    "experiment in simulation: chirp + 150 Hz band-limited noise (2.5 A "
    "open loop / 100 N closed loop), ends locked, load cell sampled at "
    "400 Hz, H1 estimate; it reports omega_n_hz, zeta and "
    "dc_gain_n_per_a from a second-order fit (open loop) or bandwidth_hz, "
    "peak_db and peak_hz (closed loop). Noise and quantization are on; "
    "friction only with --friction.")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "sea", help="SEA actuator: Bode figures and system identification",
        description=SEA_DESCRIPTION)
    sub = p.add_subparsers(dest="sea_command", metavar="SUBCOMMAND")
    sub.required = True

    b = sub.add_parser("bode", help="linearized frequency response",
                       description=run_bode.__doc__)
    b.add_argument("--closed-loop", action="store_true",
                   help="force loop instead of the open-loop plant")
    b.add_argument("--kd", type=float, default=None,
                   help="derivative gain [mA s/N] (default 0.25, eq. 2.17)")
    b.add_argument("--notch-hz", type=float, default=249.0,
                   help="notch frequency [Hz] (default 249, hip)")
    b.add_argument("--plot", metavar="OUT.png", help="write a Bode plot")
    b.add_argument("--json", action="store_true",
                   help="print the figures as JSON")
    b.set_defaults(func=_bode_main)

    s = sub.add_parser("sysid", help="simulated chirp system identification",
                       description=run_sysid.__doc__)
    s.add_argument("--closed-loop", action="store_true",
                   help="identify the force loop (100 N chirp)")
    s.add_argument("--friction", action="store_true",
                   help="transmission friction on (200 N breakaway)")
    s.add_argument("--duration", type=float, default=30.0,
                   help="excitation length [s] (default 30)")
    s.add_argument("--amplitude", type=float, default=None,
                   help="chirp amplitude (A open loop, default 2.5; "
                        "N closed loop, default 100)")
    s.add_argument("--seed", type=int, default=1, help="RNG seed")
    s.add_argument("--plot", metavar="OUT.png", help="write the H1 Bode")
    s.add_argument("--json", action="store_true",
                   help="print the figures as JSON")
    s.set_defaults(func=_sysid_main)


def _finite(d):
    out = {}
    for k, v in d.items():
        if isinstance(v, float) and not math.isfinite(v):
            out[k] = None
        else:
            out[k] = v
    return out


def run_bode(*, closed_loop=False, kd=None, notch_hz=249.0,
             plot=None) -> dict:
    """Linearizes the locked-ends SEA (or its force loop) with Drake and
    returns its frequency-domain figures; writes a Bode PNG on request."""
    from thor_drake import io
    from thor_drake.actuation import sea, sea_diagrams
    from thor_drake.analysis import frequency

    if plot is not None:
        check_plot_path(plot)
        io.check_writable(plot)
    if kd is not None and not (math.isfinite(kd) and kd >= 0):
        raise ThorInputError(f"--kd must be >= 0, got {kd}")
    bcfg = sea.SeaConfig(num_actuators=1).linearizable()
    f = np.logspace(-1, math.log10(bcfg.rate_hz / 2 * 0.999), 3000)
    if not closed_loop:
        d, _ = sea_diagrams.make_open_loop(bcfg)
        ctx = d.CreateDefaultContext()
        d.GetInputPort("motor_current").FixValue(ctx, [0.0])
        lin = frequency.linearize(d, ctx, "motor_current", "actuator_force")
        h = frequency.frequency_response(lin, f)
        poles = np.log(np.linalg.eigvals(lin.A).astype(complex)) / (
            lin.time_period)
        p = poles[np.argmax(poles.imag)]
        wn = abs(p)
        result = {"omega_n_hz": float(wn / (2 * math.pi)),
                  "zeta": float(-p.real / wn),
                  "dc_gain_n_per_a": float(np.real(
                      frequency.frequency_response(lin, [0.0])[0])),
                  "time_period_s": lin.time_period}
        curves = [("Linearize (Drake)", h, "-"),
                  ("eq. 2.16, Table 2.3", sea_diagrams.analytic_open_loop(f),
                   "--")]
        title = "SEA open loop F/I (ends locked)"
    else:
        ccfg = sea.SeaForceControllerConfig(
            num_actuators=1, notch_hz=notch_hz,
            **({} if kd is None else {"kd": kd * 1e-3}))
        d, _ = sea_diagrams.make_force_loop(bcfg, ccfg)
        ctx = d.CreateDefaultContext()
        d.GetInputPort("force_desired").FixValue(ctx, [0.0])
        lin = frequency.linearize(d, ctx, "force_desired", "actuator_force")
        h = frequency.frequency_response(lin, f)
        T, L = sea_diagrams.analytic_closed_loop(f, bcfg, ccfg)
        Tc, _ = sea_diagrams.analytic_closed_loop(f, bcfg, ccfg,
                                                  discrete=False)
        result = frequency.summary(f, h)
        result.update({
            "analytic_bandwidth_hz": frequency.bandwidth_hz(f, T),
            "continuous_bandwidth_hz": frequency.bandwidth_hz(f, Tc),
            "continuous_peak_db": frequency.resonant_peak(f, Tc)[0],
            "time_period_s": lin.time_period,
            "kd_ma_s_per_n": ccfg.kd * 1e3})
        result.update(frequency.margins(f, L))
        curves = [("Linearize (Drake)", h, "-"),
                  ("analytic, same discretisation", T, "--"),
                  ("continuous eqs. 2.16-2.19", Tc, ":")]
        title = "SEA force loop f/f_d (ends locked)"
    if plot is not None:
        with writing(plot):
            frequency.save_bode(plot, f, curves, title=title)
    return _finite(result)


def run_sysid(*, closed_loop=False, friction=False, duration=30.0,
              amplitude=None, seed=1, plot=None) -> dict:
    """Simulated Sec. 2.4.1 system identification; returns the figures."""
    from thor_drake import io
    from thor_drake.actuation import sea, sea_diagrams
    from thor_drake.analysis import frequency, sysid

    if plot is not None:
        check_plot_path(plot)
        io.check_writable(plot)
    check_seed("--seed", seed)
    if not (math.isfinite(duration) and 2.0 <= duration <= 600.0):
        raise ThorInputError(
            f"--duration must be within [2, 600] s, got {duration}")
    if amplitude is not None and not (math.isfinite(amplitude)
                                      and amplitude > 0):
        raise ThorInputError(f"--amplitude must be > 0, got {amplitude}")
    bcfg = sea.SeaConfig(num_actuators=1, friction_enabled=friction,
                         seed=seed)
    if not closed_loop:
        amp = 2.5 if amplitude is None else amplitude   # A, Sec. 2.4.1
        r = sea_diagrams.sysid_open_loop(
            bcfg, duration=duration, chirp_amplitude=amp,
            noise_rms=0.2 * amp, seed=seed)
        result = {"omega_n_hz": r["omega_n_hz"], "zeta": r["zeta"],
                  "dc_gain_n_per_a": r["dc_gain_n_per_a"],
                  "fit_rms_rel": r["fit_rms_rel"], "amplitude_a": amp}
        model = sysid.second_order(r["f_hz"], r["dc_gain_n_per_a"],
                                   r["omega_n_hz"], r["zeta"])
        label = "fitted eq. 2.16"
    else:
        amp = 100.0 if amplitude is None else amplitude  # N, Sec. 2.4.2
        r = sea_diagrams.sysid_closed_loop(
            bcfg, duration=duration, chirp_amplitude=amp,
            noise_rms=0.1 * amp, seed=seed)
        result = {k: r[k] for k in ("bandwidth_hz", "peak_db", "peak_hz",
                                    "max_abs_current")}
        result["amplitude_n"] = amp
        model = None
    result.update({"friction": friction, "duration_s": duration,
                   "sample_rate_hz": sea_diagrams.SYSID_RATE_HZ})
    if plot is not None:
        keep = (r["f_hz"] > 0) & (r["f_hz"] <= 150.0)  # excited band
        f, H = r["f_hz"][keep], r["H"][keep]
        curves = [("H1 estimate", H, ".")]
        if model is not None:
            curves.append((label, model[keep], "-"))
        with writing(plot):
            frequency.save_bode(plot, f, curves, title="SEA sysid (" + (
                "closed" if closed_loop else "open") + " loop, friction " + (
                "on" if friction else "off") + ")")
    return _finite(result)


def _print(result, as_json):
    if as_json:
        print(json.dumps(result, indent=2, sort_keys=True))
    else:
        for k in sorted(result):
            print(f"{k}: {result[k]}")


def _bode_main(args) -> int:
    _print(run_bode(closed_loop=args.closed_loop, kd=args.kd,
                    notch_hz=args.notch_hz, plot=args.plot), args.json)
    return 0


def _sysid_main(args) -> int:
    _print(run_sysid(closed_loop=args.closed_loop, friction=args.friction,
                     duration=args.duration, amplitude=args.amplitude,
                     seed=args.seed, plot=args.plot), args.json)
    return 0
