"""Plots of DCM plans in the style of the dissertation's Figs. 4.2-4.6.

Each ``fig4_*`` function returns a matplotlib Figure (Agg canvas, no
pyplot state); write it with :func:`thor_drake.io.save_figure_atomic`.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from thor_drake.planning import dcm
from thor_drake.planning.footsteps import FootstepPlan, sole_corners

_COLORS = {"dcm": "tab:blue", "vrp": "tab:red", "ecmp": "tab:green",
           "com": "tab:orange", "omega": "tab:purple", "alpha": "tab:gray"}


def two_step_plan() -> FootstepPlan:
    """The 2-step lateral example of Figs. 4.3/4.4: a 2.0 s horizon (two
    0.7 s steps with 0.2 s double support, then 0.6 s double support)."""
    return FootstepPlan.from_dict({
        "initial": {"left_foot": [0.0, 0.1, 0.0, 0.0],
                    "right_foot": [0.0, -0.1, 0.0, 0.0]},
        "com_height_m": 0.85, "single_support_com_height_m": 0.85,
        "final_double_support_s": 0.6,
        "steps": [
            {"foot": "left", "pose": [0.2, 0.1, 0.0, 0.0],
             "duration_s": 0.7, "double_support_s": 0.2},
            {"foot": "right", "pose": [0.2, -0.1, 0.0, 0.0],
             "duration_s": 0.7, "double_support_s": 0.2}]},
        source="<two-step plan of Figs. 4.3/4.4>")


def _shade_double_support(ax, plan: FootstepPlan, t0=0.0):
    for ph in plan.phases():
        if ph.kind == "double" and ph.t_end > t0:
            ax.axvspan(max(ph.t_start, t0), ph.t_end, color="0.92", lw=0)


def fig4_2(traj: dcm.DcmTrajectory, plan: FootstepPlan) -> Figure:
    """Top: reference CoM and eCMP height.  Bottom: alpha(t) and omega(t)
    from reverse-time integration (Fig. 4.2)."""
    fig = Figure(figsize=(7, 5.5))
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for ax in (ax1, ax2):
        _shade_double_support(ax, plan, traj.t[0])
    ax1.plot(traj.t, traj.com_height_nominal[:, 0], color=_COLORS["com"],
             label="CoM (nominal)")
    ax1.plot(traj.t, traj.ecmp[:, 2], color=_COLORS["ecmp"], label="eCMP")
    ax1.set_ylabel("height [m]")
    ax1.legend(loc="upper left")
    ax2.plot(traj.t, traj.alpha, color=_COLORS["alpha"], ls="--",
             label=r"$\alpha(t)$ (LIPM)")
    ax2.plot(traj.t, traj.omega, color=_COLORS["omega"],
             label=r"$\omega(t)$ (reverse-time RK2)")
    ax2.set_ylabel("natural frequency [rad/s]")
    ax2.set_xlabel("time [s]")
    ax2.legend(loc="upper left")
    fig.suptitle("CoM/eCMP height and natural frequency (cf. Fig. 4.2)")
    return fig


def fig4_3(plan: FootstepPlan | None = None,
           offsets=(-0.06, -0.03, 0.03, 0.06)) -> Figure:
    """Lateral DCM and VRP from reverse-time integration over a 2 s horizon,
    with CoM solutions of eq. 4.7 for initial CoM states consistent with
    the DCM reference (Fig. 4.3)."""
    plan = plan or two_step_plan()
    traj = dcm.plan_dcm(plan, dcm.DcmPlannerConfig(mpc_window_s=0.0))
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    _shade_double_support(ax, plan)
    ax.plot(traj.t, traj.vrp_nominal[:, 1], color=_COLORS["vrp"], label="VRP")
    ax.plot(traj.t, traj.dcm_reverse[:, 1], color=_COLORS["dcm"],
            label="DCM (reverse-time RK2)")
    for k, d in enumerate(offsets):
        x0 = traj.dcm_reverse[0] + np.array([0.0, d, 0.0])
        com = dcm.forward_rk2_com(traj.omega, traj.dcm_reverse, traj.dt, x0)
        ax.plot(traj.t, com[:, 1], color=_COLORS["com"], lw=0.8,
                label="CoM solutions" if k == 0 else None)
    ax.plot(traj.t[-1], traj.dcm_reverse[-1, 1], "o", color=_COLORS["dcm"],
            label=r"$\xi_f$")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper right", fontsize=8)
    fig.suptitle("Lateral DCM and VRP, reverse-time plan (cf. Fig. 4.3)")
    return fig


def fig4_4(plan: FootstepPlan | None = None) -> Figure:
    """Lateral DCM and VRP: reverse-time RK2 vs the 0.5 s MPC started from
    a CoM at rest (Fig. 4.4)."""
    plan = plan or two_step_plan()
    traj = dcm.plan_dcm(plan)
    N = traj.mpc_steps
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    _shade_double_support(ax, plan)
    ax.plot(traj.t, traj.vrp_nominal[:, 1], color=_COLORS["vrp"], ls="--",
            label="VRP (reverse-time)")
    ax.plot(traj.t[:N + 1], traj.vrp[:N + 1, 1], color=_COLORS["vrp"],
            label="VRP (MPC)")
    ax.plot(traj.t, traj.dcm_reverse[:, 1], color=_COLORS["dcm"], ls="--",
            label="DCM RK2")
    ax.plot(traj.t[:N + 1], traj.dcm[:N + 1, 1], color=_COLORS["dcm"],
            label="DCM MPC")
    ax.axvline(traj.t[N], color="k", lw=0.6, ls=":")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="upper right", fontsize=8)
    fig.suptitle("Reverse-time DCM vs 0.5 s MPC window (cf. Fig. 4.4)")
    return fig


def fig4_5(traj: dcm.DcmTrajectory, plan: FootstepPlan) -> Figure:
    """3-D DCM, CoM, VRP and eCMP plans with the footholds (Fig. 4.5)."""
    fig = Figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    poses = [plan.initial_left_foot, plan.initial_right_foot] + [
        s.pose for s in plan.steps]
    for p in poses:
        c = sole_corners(p)
        c = np.vstack([c, c[:1]])
        ax.plot(c[:, 0], c[:, 1], np.full(len(c), p[2]), color="k", lw=0.8)
    for name, arr in (("eCMP", traj.ecmp), ("VRP", traj.vrp),
                      ("DCM", traj.dcm), ("CoM", traj.com)):
        ax.plot(arr[:, 0], arr[:, 1], arr[:, 2],
                color=_COLORS[name.lower()], label=name)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    lo = np.min([traj.ecmp.min(0), traj.vrp.min(0)], axis=0)
    hi = np.max([traj.ecmp.max(0), traj.vrp.max(0)], axis=0)
    span = max(hi - lo)
    mid = 0.5 * (hi + lo)
    ax.set_xlim(mid[0] - span / 2, mid[0] + span / 2)
    ax.set_ylim(mid[1] - span / 2, mid[1] + span / 2)
    ax.set_zlim(max(0.0, mid[2] - span / 2), mid[2] + span / 2)
    ax.legend(loc="upper left")
    fig.suptitle("DCM, CoM, VRP and eCMP plans (cf. Fig. 4.5)")
    return fig


def fig4_6(traj_tv: dcm.DcmTrajectory, traj_const: dcm.DcmTrajectory,
           plan: FootstepPlan) -> Figure:
    """DCM and net contact force for time-varying vs constant omega
    (Fig. 4.6)."""
    fig = Figure(figsize=(9, 7))
    axes = fig.subplots(3, 2, sharex=True)
    f_tv, f_c = traj_tv.contact_force(), traj_const.contact_force()
    for i, lab in enumerate("xyz"):
        for ax in axes[i]:
            _shade_double_support(ax, plan, traj_tv.t[0])
        axes[i, 0].plot(traj_tv.t, traj_tv.dcm[:, i], color=_COLORS["dcm"],
                        label=r"time-varying $\omega$")
        axes[i, 0].plot(traj_const.t, traj_const.dcm[:, i], color="k",
                        ls="--", label=r"constant $\omega_0$")
        axes[i, 0].set_ylabel(f"DCM {lab} [m]")
        axes[i, 1].plot(traj_tv.t, f_tv[:, i], color=_COLORS["vrp"])
        axes[i, 1].plot(traj_const.t, f_c[:, i], color="k", ls="--")
        axes[i, 1].set_ylabel(f"force {lab} [N]")
    axes[0, 0].legend(fontsize=8)
    axes[2, 0].set_xlabel("time [s]")
    axes[2, 1].set_xlabel("time [s]")
    fig.suptitle("DCM and net contact force: time-varying vs constant omega "
                 f"(cf. Fig. 4.6, m = {traj_tv.mass_kg:g} kg)")
    fig.tight_layout()
    return fig


def summary(traj: dcm.DcmTrajectory, plan: FootstepPlan) -> Figure:
    """One-page summary for ``thor-drake dcm-plan --plot``: x, y, z of the
    eCMP, VRP, DCM and CoM, and omega."""
    fig = Figure(figsize=(9, 7))
    axes = fig.subplots(2, 2, sharex=True).ravel()
    for i, lab in enumerate("xyz"):
        ax = axes[i]
        _shade_double_support(ax, plan, traj.t[0])
        for name, arr in (("eCMP", traj.ecmp), ("VRP", traj.vrp),
                          ("DCM", traj.dcm), ("CoM", traj.com)):
            ax.plot(traj.t, arr[:, i], color=_COLORS[name.lower()],
                    label=name)
        ax.set_ylabel(f"{lab} [m]")
    axes[0].legend(fontsize=8)
    _shade_double_support(axes[3], plan, traj.t[0])
    axes[3].plot(traj.t, traj.omega, color=_COLORS["omega"],
                 label=r"$\omega$")
    axes[3].plot(traj.t, traj.alpha, color=_COLORS["alpha"], ls="--",
                 label=r"$\alpha$")
    axes[3].set_ylabel("rad/s")
    axes[3].legend(fontsize=8)
    for ax in axes[2:]:
        ax.set_xlabel("time [s]")
    mode = "constant omega" if traj.constant_omega else "time-varying omega"
    fig.suptitle(f"DCM plan ({mode}): {plan.source}")
    fig.tight_layout()
    return fig
