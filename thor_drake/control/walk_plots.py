"""Walking figures from a finished run (Figs. 2.17, 3.9-3.11 on cement,
Fig. 4.8 over cinder blocks).

:func:`walk_series` collects, from the loggers of a run with the step
behaviour, the DCM reference and estimate, the VRP command, the plan's
VRP and eCMP, the optimized and the F/T-measured CoP, the optimized and
measured left-foot force, the hip yaw and roll torques (commanded and
applied), the true sole positions and the support state;
:func:`plot_dcm_vrp` draws Fig. 4.8 (x, y, z of the DCM reference, the
true DCM and the VRP reference, with the soles) and :func:`plot_walk`

* ``fig2_17``: hip yaw and roll torques of both legs, the whole-body
  controller's feedforward command and the station's torque estimate;
* ``fig3_9``: DCM reference, estimated and true DCM, VRP command (x, y);
* ``fig3_10``: left-foot vertical force, optimized (QP) and measured (F/T);
* ``fig3_11``: CoP reference (eCMP), optimized and measured CoP (x, y).
"""

from pathlib import Path

import numpy as np

from thor_drake import conventions as cv


def _find(diagram, name):
    try:
        return diagram.GetSubsystemByName(name)
    except RuntimeError:
        return None


#: The joints of Fig. 2.17, in the order of the ``tau_hip_*`` rows.
HIP_YAW_ROLL_JOINTS = ("l_hip_yaw", "l_hip_roll", "r_hip_yaw", "r_hip_roll")


def walk_series(result) -> dict:
    """The time series of a walk (arrays, world frame, metres, N, N m).

    ``tau_hip_commanded`` (on ``t``) is the whole-body controller's
    joint torque feedforward and ``tau_hip_applied`` (on ``t_state``) the
    station's ``joint_torque_estimated`` (ideal actuation: the torque
    applied to the joint; SEAs: the load-cell estimate), rows in
    :data:`HIP_YAW_ROLL_JOINTS` order, each positive about its joint axis
    (conventions: yaw +z, roll +x of the parent frame).  ``vrp_ref``
    (on ``t``) is the DCM plan's VRP (the behaviour's ``vrp_reference``),
    ``vrp`` the tracking law's command (eq. 3.19); ``soles`` (2, 3, N on
    ``t_state``) the true left and right sole-bottom positions;
    ``com_height`` the plan's single-support CoM height above the support
    foot (m)."""
    from thor_drake.control.walk_metrics import (measured_cop,
                                                 sole_load_below_sensor)
    from thor_drake.metrics import true_dcm
    from thor_drake.model import SOLE_DEPTH

    built, ctx = result.built, result.context
    d = built.diagram
    beh = _find(d, "step_behavior")
    if beh is None:
        from thor_drake.errors import ThorInputError

        raise ThorInputError("walking figures need a scenario with "
                             "controller.behavior: !Walk")
    wl = _find(d, "log_wbc").FindLog(ctx)
    t, W = wl.sample_times(), wl.data()
    ecmp = _find(d, "log_ecmp_reference").FindLog(ctx).data()
    vrp_ref = _find(d, "log_vrp_reference").FindLog(ctx).data()
    sup = _find(d, "log_support").FindLog(ctx).data()
    F = _find(d, "log_wbc_forces").FindLog(ctx).data()
    hips = [cv.CONTROLLED_JOINTS.index(j) for j in HIP_YAW_ROLL_JOINTS]
    tau_cmd = _find(d, "log_wbc_tau").FindLog(ctx).data()[hips]
    tau_applied = built.loggers["torque"].FindLog(ctx).data()[hips]
    plant = built.info.plant
    robot = built.info.robot_instance
    xs = built.loggers["state"].FindLog(ctx)
    ts, X = xs.sample_times(), xs.data()
    dcm_true = true_dcm(plant, robot, X, ts, t, W[14],
                        fallback_omega=np.sqrt(9.81 / 0.8))
    pc = plant.CreateDefaultContext()
    soles = [plant.GetBodyByName(cv.SOLE_BODIES[f], robot) for f in cv.FEET]
    load = sole_load_below_sensor(plant, robot)
    logs = [built.loggers[f"wrench_{f}"].FindLog(ctx).data()
            for f in cv.FEET]
    cop_meas = np.full((2, len(ts)), np.nan)
    sole_p = np.zeros((2, 3, len(ts)))
    fz_meas = np.zeros(len(ts))
    for i in range(len(ts)):
        plant.SetPositionsAndVelocities(pc, X[:, i])
        X_soles = [plant.EvalBodyPoseInWorld(pc, b) for b in soles]
        for k, X_s in enumerate(X_soles):
            # The sole bottom: SOLE_DEPTH below the sole body's origin.
            sole_p[k, :, i] = (X_s.translation()
                               - SOLE_DEPTH * X_s.rotation().matrix()[:, 2])
        cop, _, ground = measured_cop((logs[0][:, i], logs[1][:, i]),
                                      X_soles, load)
        fz_meas[i] = ground[0][5]
        if cop is not None:
            cop_meas[:, i] = cop
    return {"t": t, "dcm_ref": W[0:3], "dcm_est": W[3:6], "vrp": W[6:9],
            "vrp_ref": vrp_ref, "cop_opt": W[9:11], "ecmp": ecmp,
            "support": sup, "soles": sole_p,
            "com_height": beh.plan.single_support_com_height_m,
            "fz_left_opt": F[0:12].reshape(4, 3, -1)[:, 2].sum(0),
            "t_state": ts, "dcm_true": dcm_true, "cop_measured": cop_meas,
            "fz_left_measured": fz_meas, "tau_hip_commanded": tau_cmd,
            "tau_hip_applied": tau_applied}


def _shade_single_support(ax, s):
    """Shades the single-support intervals (one foot's weight 0)."""
    single = np.min(s["support"], axis=0) <= 0.0
    t = s["t"]
    edges = np.flatnonzero(np.diff(np.concatenate([[0], single.astype(int),
                                                   [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[a], t[min(b, len(t) - 1)], color="0.9", lw=0)


def plot_walk(series: dict, out_dir) -> list:
    """Writes fig3_9_dcm.png, fig3_10_left_foot_force.png,
    fig3_11_cop.png and fig2_17_hip_torques.png into ``out_dir``; returns
    the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from thor_drake.io import make_output_dir, save_figure_atomic

    out_dir = make_output_dir(out_dir)
    s = series
    paths = []
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for a, ax in enumerate(axes):
        _shade_single_support(ax, s)
        ax.plot(s["t"], s["dcm_ref"][a], "k--", label="DCM reference")
        ax.plot(s["t"], s["dcm_est"][a], label="DCM estimated")
        ax.plot(s["t_state"], s["dcm_true"][a], lw=0.8, label="DCM true")
        ax.plot(s["t"], s["vrp"][a], lw=0.8, label="VRP command")
        ax.set_ylabel(f"{'xy'[a]} (m)")
    axes[0].legend(loc="upper left", fontsize=8)
    axes[0].set_title("Fig. 3.9: DCM tracking while walking (grey: single "
                      "support)")
    axes[1].set_xlabel("t (s)")
    fig.tight_layout()
    paths.append(out_dir / "fig3_9_dcm.png")
    save_figure_atomic(fig, paths[-1], dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(9, 3.5))
    _shade_single_support(ax, s)
    ax.plot(s["t"], s["fz_left_opt"], label="optimized (QP)")
    ax.plot(s["t_state"], s["fz_left_measured"], lw=0.8,
            label="measured (F/T)")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("left foot f_z (N)")
    ax.set_title("Fig. 3.10: left foot normal force")
    ax.legend(fontsize=8)
    # The landing at t ~ 0 spikes far above the walk: scale to the walk.
    late = s["t_state"] > 0.5
    if late.any():
        ax.set_ylim(-50.0, 1.3 * max(np.max(s["fz_left_measured"][late]),
                                     np.max(s["fz_left_opt"])) + 50.0)
    fig.tight_layout()
    paths.append(out_dir / "fig3_10_left_foot_force.png")
    save_figure_atomic(fig, paths[-1], dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for a, ax in enumerate(axes):
        _shade_single_support(ax, s)
        ax.plot(s["t"], s["ecmp"][a], "k--", label="CoP reference (eCMP)")
        ax.plot(s["t"], s["cop_opt"][a], label="optimized CoP")
        ax.plot(s["t_state"], s["cop_measured"][a], lw=0.8,
                label="measured CoP (F/T)")
        ax.set_ylabel(f"{'xy'[a]} (m)")
    axes[0].legend(loc="upper left", fontsize=8)
    axes[0].set_title("Fig. 3.11: CoP while walking")
    axes[1].set_xlabel("t (s)")
    fig.tight_layout()
    paths.append(out_dir / "fig3_11_cop.png")
    save_figure_atomic(fig, paths[-1], dpi=110)
    plt.close(fig)
    paths.append(_plot_hip_torques(s, out_dir / "fig2_17_hip_torques.png"))
    return paths


def stance_sole_height(series: dict) -> np.ndarray:
    """The true stance sole's height (m) on ``t_state`` in single support
    (the foot whose support weight is not 0), NaN in double support."""
    s = series
    j = np.clip(np.searchsorted(s["t"], s["t_state"], side="right") - 1,
                0, len(s["t"]) - 1)
    w = s["support"][:, j]
    single = np.min(w, axis=0) <= 0.0
    k = np.argmax(w, axis=0)
    z = s["soles"][k, 2, np.arange(len(k))]
    return np.where(single, z, np.nan)


def plot_dcm_vrp(series: dict, path):
    """Fig. 4.8: x, y and z of the reference DCM, the true DCM and the
    plan's VRP, with the true soles (x, y; in z the stance sole's height
    plus the plan's single-support CoM height, where the VRP and the DCM
    ride in single support); grey: single support.  Writes ``path``;
    returns it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from thor_drake.io import make_output_dir, save_figure_atomic

    s = series
    path = Path(path)
    make_output_dir(path.parent)
    h = s["com_height"]
    # The controller's first tick logs at one period: skip the zeros.
    t, ok = s["t"], s["t"] > 0.0
    ts = s["t_state"]
    stance_z = stance_sole_height(s)
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for a, ax in enumerate(axes):
        _shade_single_support(ax, s)
        if a < 2:
            for k, (side, ls) in enumerate((("left", "-"),
                                            ("right", ":"))):
                ax.plot(ts, s["soles"][k, a], ls, color="0.45", lw=0.9,
                        label=f"{side} sole")
        else:
            ax.plot(ts, stance_z + h, color="0.45", lw=2.0,
                    label=f"stance sole + {h:g} m")
        ax.plot(t[ok], s["dcm_ref"][a, ok], "k--", label="DCM reference")
        ax.plot(ts, s["dcm_true"][a], "C0", lw=1.0, label="DCM true")
        ax.plot(t[ok], s["vrp_ref"][a, ok], "C3", lw=1.0,
                label="VRP reference")
        ax.set_ylabel(f"{'xyz'[a]} (m)")
        if a != 1:
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0),
                      fontsize=8)
    axes[0].set_title("Fig. 4.8: DCM and VRP while walking (grey: single "
                      "support)")
    axes[2].set_xlabel("t (s)")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)
    return path


def _plot_hip_torques(s, path):
    """Fig. 2.17: hip yaw (top) and roll (bottom) torques of both legs,
    commanded (dashed) and applied (solid)."""
    import matplotlib.pyplot as plt

    from thor_drake.io import save_figure_atomic

    fig, axes = plt.subplots(2, 1, figsize=(10.5, 6), sharex=True)
    for a, (ax, axis) in enumerate(zip(axes, ("yaw", "roll"))):
        _shade_single_support(ax, s)
        for k, (side, color) in enumerate((("left", "C0"),
                                           ("right", "C1"))):
            row = 2 * k + a
            ax.plot(s["t"], s["tau_hip_commanded"][row], "--", color=color,
                    lw=0.8, label=f"{side}, commanded")
            ax.plot(s["t_state"], s["tau_hip_applied"][row], color=color,
                    lw=1.0, label=f"{side}, applied")
        ax.set_ylabel(f"hip {axis} torque (N m)")
    # Outside the axes: the roll torques fill the panel in single support.
    axes[0].legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    axes[0].set_title("Fig. 2.17: hip yaw and roll torques while walking "
                      "(grey: single support)")
    axes[1].set_xlabel("t (s)")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)
    return path


def cop_error_norm(series: dict) -> tuple:
    """(t, |CoP error|): the horizontal distance (m) between the F/T CoP
    of the loaded feet and the eCMP reference (the CoP reference of
    Fig. 3.11) on ``t_state``, NaN where no foot carries load; and the
    support state on the same samples (0 double, 1 single support), the
    two curves of Fig. 3.12."""
    s = series
    j = np.clip(np.searchsorted(s["t"], s["t_state"], side="right") - 1,
                0, len(s["t"]) - 1)
    err = np.linalg.norm(s["cop_measured"] - s["ecmp"][0:2, j], axis=0)
    single = (np.min(s["support"][:, j], axis=0) <= 0.0).astype(float)
    return s["t_state"], err, single


def plot_cop_error(series_by_name: dict, path, *, fell=None):
    """Fig. 3.12: top, the horizontal CoP error norm (F/T CoP against the
    eCMP reference) of each walk; bottom, its support state (0 double,
    1 single support).  ``series_by_name``: {label: walk_series};
    ``fell``: {label: fall time or None}, marked on the curve.  Writes
    ``path``; returns it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from thor_drake.io import make_output_dir, save_figure_atomic

    path = Path(path)
    make_output_dir(path.parent)
    fell = fell or {}
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True,
                             gridspec_kw={"height_ratios": [3, 1]})
    for k, (name, s) in enumerate(series_by_name.items()):
        t, err, single = cop_error_norm(s)
        ok = t > 0.0
        t_fall = fell.get(name)
        if t_fall is not None:
            ok &= t <= t_fall
        label = name if t_fall is None else f"{name} (fell at {t_fall:.1f} s)"
        axes[0].plot(t[ok], 100.0 * err[ok], f"C{k}", lw=0.8, label=label)
        axes[1].plot(t[ok], single[ok] + 0.04 * k, f"C{k}", lw=0.9)
        if t_fall is not None:
            axes[0].axvline(t_fall, color=f"C{k}", ls=":", lw=1.0)
    axes[0].set_ylabel("|CoP error| (cm)")
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title("Fig. 3.12: horizontal CoP error while walking")
    axes[1].set_yticks([0, 1])
    axes[1].set_yticklabels(["double", "single"])
    axes[1].set_ylabel("support")
    axes[1].set_xlabel("t (s)")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)
    return path
