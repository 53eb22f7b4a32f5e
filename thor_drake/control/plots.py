"""Plots like Figs. 3.6-3.7: DCM, VRP and CoP with their references over a
push while balancing.

``push_response_series(result)`` extracts the time series from a finished
run (``thor_drake.run.run``); ``plot_push_response(series, path)`` draws
them: per horizontal axis the DCM reference, the estimated DCM (what the
controller saw), the true DCM (cheat), the commanded VRP (eq. 3.19), the
optimized CoP (QP output) and the CoP measured by the foot F/T sensors,
with the support foot's virtual heel/toe region shaded (Fig. 3.7), plus the
DCM error norm against the true state.
"""

import numpy as np

from thor_drake import conventions as cv


def push_response_series(result) -> dict:
    """Time series of a run with the whole-body controller."""
    from thor_drake.metrics import foot_cop
    from thor_drake.control.wbc import contact_corners

    built, ctx = result.built, result.context
    d = built.diagram
    wl = d.GetSubsystemByName("log_wbc").FindLog(ctx)
    t, W = wl.sample_times(), wl.data()
    ticked = W[14] > 0          # before the first controller tick: no data
    t, W = t[ticked], W[:, ticked]
    plant = built.info.plant
    robot = built.info.robot_instance
    xs = built.loggers["state"].FindLog(ctx)
    ts, X = xs.sample_times(), xs.data()
    pc = plant.CreateDefaultContext()
    soles = [plant.GetBodyByName(cv.SOLE_BODIES[f], robot) for f in cv.FEET]
    dcm_true = np.zeros((3, len(ts)))
    X_soles = []
    for i in range(len(ts)):
        plant.SetPositionsAndVelocities(pc, X[:, i])
        j = max(np.searchsorted(t, ts[i], side="right") - 1, 0)
        om = W[14, j] if W[14, j] > 0 else np.sqrt(9.81 / 0.8)
        dcm_true[:, i] = (plant.CalcCenterOfMassPositionInWorld(pc, [robot])
                          + plant.CalcCenterOfMassTranslationalVelocityInWorld(
                              pc, [robot]) / om)
        X_soles.append([plant.EvalBodyPoseInWorld(pc, b) for b in soles])
    cop_meas = np.full((2, len(ts)), np.nan)
    logs = [built.loggers[f"wrench_{f}"].FindLog(ctx) for f in cv.FEET]
    tf = logs[0].sample_times()
    for i in range(len(tf)):
        k = min(np.searchsorted(ts, tf[i]), len(ts) - 1)
        num, fz = np.zeros(2), 0.0
        for f in range(2):
            w = logs[f].data()[:, i]
            if w[5] > 20.0:
                num += w[5] * X_soles[k][f].multiply(foot_cop(w))[0:2]
                fz += w[5]
        if fz > 0:
            cop_meas[:, min(k, len(ts) - 1)] = num / fz
    cfg = built.scenario.controller
    beh = cfg.behavior
    support = (cv.FEET.index(beh.support_foot)
               if getattr(beh, "mode", None) == "single" else None)
    region = None
    if support is not None:
        c = X_soles[-1][support].multiply(contact_corners(
            cfg.contact_inset_m))
        region = (c[0].min(), c[0].max(), c[1].min(), c[1].max())
    return {"t": t, "dcm_ref": W[0:3], "dcm_est": W[3:6], "vrp": W[6:9],
            "cop_opt": W[9:11], "t_state": ts, "dcm_true": dcm_true,
            "cop_measured": cop_meas, "support_region": region,
            "push": built.scenario.push}


def plot_push_response(series: dict, path, *, title=None) -> None:
    """Writes the Fig. 3.7-style figure (PNG/SVG/PDF by suffix)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from thor_drake.io import save_figure_atomic

    s = series
    fig, axes = plt.subplots(3, 1, figsize=(8, 9), sharex=True)
    for a, (ax, name) in enumerate(zip(axes[:2], ("x", "y"))):
        ax.plot(s["t"], s["dcm_ref"][a], "k--", label="DCM reference")
        ax.plot(s["t"], s["dcm_est"][a], label="DCM (estimated)")
        ax.plot(s["t_state"], s["dcm_true"][a], alpha=0.7,
                label="DCM (true)")
        ax.plot(s["t"], s["vrp"][a], label="VRP command (eq. 3.19)")
        ax.plot(s["t"], s["cop_opt"][a], label="CoP (QP, admissible)")
        m = np.isfinite(s["cop_measured"][a])
        ax.plot(s["t_state"][m], s["cop_measured"][a][m], ".", ms=2,
                label="CoP (F/T measured)")
        if s["support_region"] is not None:
            lo, hi = s["support_region"][2 * a:2 * a + 2]
            ax.axhspan(lo, hi, color="0.9", zorder=0,
                       label="virtual heel-toe region")
        ax.set_ylabel(f"{name} (m)")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=7, ncol=2, loc="upper left")
    j = np.searchsorted(s["t"], s["t_state"], side="right") - 1
    ok = j >= 0
    j = np.maximum(j, 0)
    err = np.linalg.norm(s["dcm_true"][:, ok]
                         - s["dcm_ref"][:, j[ok]], axis=0)
    axes[2].plot(s["t_state"][ok], 1e3 * err)
    axes[2].axhline(10.0, color="r", ls=":", label="1 cm")
    axes[2].set_ylabel("|DCM error| (mm, true)")
    axes[2].set_xlabel("time (s)")
    axes[2].legend(fontsize=7)
    axes[2].grid(True, alpha=0.3)
    if s["push"] is not None:
        for ax in axes:
            ax.axvspan(s["push"].time_s, s["push"].time_s
                       + s["push"].duration_s, color="r", alpha=0.15)
    fig.suptitle(title or "Balancing with DCM tracking after a push "
                 "(cf. Figs. 3.6-3.7)")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=120)
    plt.close(fig)
