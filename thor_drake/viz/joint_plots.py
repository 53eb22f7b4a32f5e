"""Plots of the joint-space experiments (Figs. 2.13-2.15 style)."""

from thor_drake import conventions as cv
from thor_drake.io import save_figure_atomic

N = len(cv.LEG_JOINTS)


def plot_chirp(logs, path):
    """Fig. 2.13: position, velocity and torque setpoints and estimates of
    the hip yaw and roll during the chirp; Fig. 2.14's velocity estimates."""
    import matplotlib.pyplot as plt

    from thor_drake.actuation.leg_experiments import ROLL, YAW

    t, x = logs["state"]
    _, q_ref = logs["reference"]
    _, v_ref = logs["velocity_reference"]
    _, ff = logs["feedforward"]
    _, tau = logs["torque_measured"]
    _, v_sea = logs["velocity_sea"]
    _, v_enc = logs["velocity_encoder"]
    fig, axes = plt.subplots(4, 2, figsize=(11, 10), sharex=True)
    for col, (i, name) in enumerate(((YAW, "hip yaw"), (ROLL, "hip roll"))):
        ax = axes[0, col]
        ax.plot(t, q_ref[i], "k--", label="setpoint")
        ax.plot(t, x[i], label="measured")
        ax.set_ylabel("position (rad)")
        ax.set_title(name)
        ax = axes[1, col]
        ax.plot(t, v_ref[i], "k--", label="setpoint")
        ax.plot(t, x[N + i], label="true")
        ax.set_ylabel("velocity (rad/s)")
        ax = axes[2, col]
        ax.plot(t, ff[i], "k--", label="feedforward")
        ax.plot(t, tau[i], label="measured (load cells)")
        ax.set_ylabel("torque (N m)")
        ax = axes[3, col]
        ax.plot(t, v_enc[i] - x[N + i], label="encoder derivative",
                alpha=0.8)
        ax.plot(t, v_sea[i] - x[N + i], label="eq. 2.14", alpha=0.8)
        ax.set_ylabel("velocity error (rad/s)")
        ax.set_xlabel("time (s)")
        for a in axes[:, col]:
            a.grid(True, alpha=0.3)
            a.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)


def plot_velocity_estimates(logs, figures, path, *, window=(4.0, 4.6)):
    """Fig. 2.14: the hip roll velocity against its two estimates, eq. 2.14
    (load cells + motor encoders) and the filtered absolute-encoder
    derivative, over a short window; their errors; and each error split
    into the D(s) lag and the sensor noise (``figures`` from
    :func:`~thor_drake.actuation.leg_experiments.hip_chirp`)."""
    import matplotlib.pyplot as plt
    import numpy as np

    from thor_drake.actuation.leg_experiments import ROLL

    t, x = logs["state"]
    _, v_sea = logs["velocity_sea"]
    _, v_enc = logs["velocity_encoder"]
    sel = (t >= window[0]) & (t <= window[1])
    v = x[N + ROLL]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4),
                             gridspec_kw={"width_ratios": [2, 2, 1]})
    ax = axes[0]
    ax.plot(t[sel], v_enc[ROLL, sel], label="encoder derivative", alpha=0.8)
    ax.plot(t[sel], v_sea[ROLL, sel], label="eq. 2.14", alpha=0.8)
    ax.plot(t[sel], v[sel], "k--", label="true")
    ax.set_ylabel("hip roll velocity (rad/s)")
    ax = axes[1]
    ax.plot(t[sel], v_enc[ROLL, sel] - v[sel], label="encoder derivative",
            alpha=0.8)
    ax.plot(t[sel], v_sea[ROLL, sel] - v[sel], label="eq. 2.14", alpha=0.8)
    ax.set_ylabel("error against true (rad/s)")
    for a in axes[:2]:
        a.set_xlabel("time (s)")
        a.grid(True, alpha=0.3)
        a.legend(loc="upper left", fontsize=8)
    ax = axes[2]
    f = figures["roll"]["velocity_estimates"]
    paths = ("sea", "encoder")
    pos = np.arange(len(paths))
    width = 0.27
    for k, (label, values) in enumerate((
            ("D(s) lag", [f["lag_rms"][p] for p in paths]),
            ("sensor noise", [f["noise_rms"][p] for p in paths]),
            ("noise predicted", [f["noise_rms_predicted"][p]
                                 for p in paths]))):
        ax.bar(pos + (k - 1) * width, values, width, label=label)
    ax.set_xticks(pos, ["eq. 2.14", "encoder"])
    ax.set_ylabel("RMS over the chirp (rad/s)")
    ax.legend(fontsize=8)
    ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle("Hip roll velocity estimates during the chirp (Fig. 2.14)")
    fig.tight_layout()
    save_figure_atomic(fig, path, dpi=110)
    plt.close(fig)
