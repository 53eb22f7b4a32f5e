"""Run metrics: the JSON ``thor-drake run`` prints and writes.

``compute_metrics(built, root_context, wall_time_s)`` reads the loggers of
a finished run (true state and contacts: cheats, for metrics only) and
merges the dicts of the functions in :data:`CONTRIBUTORS`, each a
``(RunLogs) -> dict``.  To add metrics, write such a function and append it
to ``CONTRIBUTORS`` (or pass ``contributors=``); document every key it
returns in docs/metrics.md (a test checks the table is complete).

Time windows (``metrics.settle_time_s`` = S, run length T):

- steady state: samples with t >= S.  ``run`` rejects 0 < T < S + one
  sample period (:func:`check_duration`); T = 0 (build only) gives
  ``steady_state: false`` and null steady-state metrics.
- landing: samples with t < S.
- whole run: every sample.
"""

import dataclasses as dc
import math
from typing import Callable, Optional

import numpy as np

from thor_drake import conventions as cv
from thor_drake.errors import ThorInputError
from thor_drake.station import CONTACT_SUMMARY

GRAVITY = 9.81

#: Fall criteria in priority order (the reason given when several start
#: at the same sample).
FALL_REASONS = ("non_foot_contact", "pelvis_low", "pelvis_high",
                "torso_tilt", "airborne")


def check_duration(scenario, duration: float, *, name="duration") -> None:
    """Raises ThorInputError unless ``duration`` is 0 (build only) or
    leaves the steady-state window at least two samples."""
    m = scenario.metrics
    if duration == 0 or duration >= m.settle_time_s + m.sample_period_s:
        return
    raise ThorInputError(
        f"{name} {duration:g} s is shorter than metrics.settle_time_s "
        f"{m.settle_time_s:g} s plus one metrics.sample_period_s "
        f"({m.sample_period_s:g} s): the steady-state metrics would have "
        "fewer than two samples; simulate longer or lower "
        "metrics.settle_time_s (duration 0 builds only)")


# ---------------------------------------------------------------------------
# Geometry helpers
# ---------------------------------------------------------------------------
def signed_distance_to_polygon(p, vertices) -> float:
    """Distance of ``p`` to the boundary of the convex hull of
    ``vertices`` (2-D), positive inside, negative outside."""
    from scipy.spatial import ConvexHull

    pts = np.asarray(vertices, float)
    hull = ConvexHull(pts)
    # hull.equations: n . x + d <= 0 inside, |n| = 1.
    d = hull.equations[:, :2] @ np.asarray(p, float) + hull.equations[:, 2]
    if np.all(d <= 0):
        return float(-np.max(d))
    # Outside: distance to the polygon's nearest point.
    from thor_drake.control.step_adjustment import nearest_in_hull

    p = np.asarray(p, float)
    return -float(np.linalg.norm(p - nearest_in_hull(p, pts)))


def foot_cop(wrench, depth=0.035):
    """CoP in the sole frame at the sole bottom (z = -depth below the F/T
    sensor) from the measured [torque; force] at the sensor."""
    tx, ty, _, fx, fy, fz = wrench
    return np.array([(-ty - depth * fx) / fz, (tx - depth * fy) / fz,
                     -depth])


# ---------------------------------------------------------------------------
# Fall detection
# ---------------------------------------------------------------------------
def detect_fall(t, *, non_foot, pelvis_height, torso_tilt, sole_contact,
                config):
    """The first fall of a run.

    Args:
        t: (N) sample times (s).
        non_foot: (N) bool, a THOR body other than a sole touches.
        pelvis_height: (N) pelvis height above the terrain under it (m).
        torso_tilt: (N) angle of the torso z axis from vertical (rad).
        sole_contact: (2, N) bool, each sole touches anything.
        config: MetricsConfig (the thresholds).

    Returns:
        (fell_time_s, fell_reason), or (None, None): the first sample where
        a criterion holds, and its name (FALL_REASONS order on ties).
        Airborne means no sole contact for more than
        ``config.fall_airborne_s`` after the first touchdown.
    """
    t = np.asarray(t, float)
    airborne = np.zeros(len(t), bool)
    touching = np.any(np.asarray(sole_contact, bool), axis=0)
    last_touch = None
    for i in range(len(t)):
        if touching[i]:
            last_touch = t[i]
        elif last_touch is not None:
            airborne[i] = t[i] - last_touch > config.fall_airborne_s + 1e-9
    flags = {
        "non_foot_contact": np.asarray(non_foot, bool),
        "pelvis_low": np.asarray(pelvis_height) <
        config.fall_pelvis_height_min_m,
        "pelvis_high": np.asarray(pelvis_height) >
        config.fall_pelvis_height_max_m,
        "torso_tilt": np.asarray(torso_tilt) > config.fall_torso_tilt_rad,
        "airborne": airborne,
    }
    first, reason = None, None
    for name in FALL_REASONS:
        hits = np.flatnonzero(flags[name])
        if hits.size and (first is None or hits[0] < first):
            first, reason = int(hits[0]), name
    if first is None:
        return None, None
    return float(t[first]), reason


#: Simulated time between two checks of ``metrics.stop_after_fall_s`` (s).
FALL_CHECK_PERIOD_S = 0.25


def fallen_now(built, root_context) -> bool:
    """Whether THOR's current plant state meets a lasting fall criterion:
    the pelvis outside its height band above the terrain under it, or the
    torso tilted past ``metrics.fall_torso_tilt_rad`` (the criteria of
    :func:`detect_fall` that a fallen robot keeps meeting)."""
    m = built.scenario.metrics
    plant = built.info.plant
    ctx = plant.GetMyContextFromRoot(root_context)
    robot = built.info.robot_instance
    p = plant.EvalBodyPoseInWorld(
        ctx, plant.GetBodyByName(cv.PELVIS_BODY, robot)).translation()
    height = p[2] - built.info.terrain.height_at(p[0], p[1])
    z = plant.EvalBodyPoseInWorld(
        ctx, plant.GetBodyByName(cv.TORSO_BODY, robot)).rotation().matrix()
    tilt = math.acos(float(np.clip(z[2, 2], -1.0, 1.0)))
    return bool(not m.fall_pelvis_height_min_m <= height
                <= m.fall_pelvis_height_max_m
                or tilt > m.fall_torso_tilt_rad)


def advance(simulator, built, duration: float) -> bool:
    """``simulator.AdvanceTo(duration)``, or to
    ``metrics.stop_after_fall_s`` after the first check that finds THOR
    fallen (:func:`fallen_now`, every :data:`FALL_CHECK_PERIOD_S`).
    Returns whether the run stopped early."""
    wait = built.scenario.metrics.stop_after_fall_s
    if wait is None:
        simulator.AdvanceTo(duration)
        return False
    context = simulator.get_context()
    t = context.get_time()
    while t < duration:
        t = min(duration, t + FALL_CHECK_PERIOD_S)
        simulator.AdvanceTo(t)
        if fallen_now(built, context):
            end = t + wait
            if end < duration:
                simulator.AdvanceTo(end)
                return True
            simulator.AdvanceTo(duration)
            return False
    return False


# ---------------------------------------------------------------------------
# The logged run
# ---------------------------------------------------------------------------
@dc.dataclass
class RunLogs:
    """A finished run's logs, as the metric contributors read them.

    Attributes:
        built: the BuiltDiagram.
        context: the root context after the run.
        wall_time_s: wall-clock time of the simulation (s).
        t: (N) sample times of the state and contact loggers (s).
        state: (nx, N) true plant state [q; v].
        contact: (len(CONTACT_SUMMARY), N) ContactMonitor samples.
        settle_time_s: start of the steady-state window (s).
        steady_state: True when the window holds at least two samples.
    """
    built: object
    context: object
    wall_time_s: float
    t: np.ndarray
    state: np.ndarray
    contact: np.ndarray
    settle_time_s: float
    steady_state: bool
    _poses: Optional[list] = None

    @property
    def scenario(self):
        return self.built.scenario

    @property
    def plant(self):
        return self.built.info.plant

    @property
    def steady(self) -> np.ndarray:
        """(N) bool: the samples of the steady-state window."""
        return self.t >= self.settle_time_s

    def contact_row(self, name) -> np.ndarray:
        return self.contact[CONTACT_SUMMARY.index(name)]

    def mass_kg(self) -> float:
        plant = self.plant
        return float(plant.CalcTotalMass(plant.CreateDefaultContext(),
                                         [self.built.info.robot_instance]))

    def body_poses(self, names=(cv.PELVIS_BODY, cv.TORSO_BODY,
                                *cv.SOLE_BODIES.values())):
        """Per sample, {body name: RigidTransform X_WB} (computed once)."""
        if self._poses is None:
            plant = self.plant
            robot = self.built.info.robot_instance
            ctx = plant.CreateDefaultContext()
            bodies = {n: plant.GetBodyByName(n, robot) for n in names}
            self._poses = []
            for i in range(self.state.shape[1]):
                plant.SetPositionsAndVelocities(ctx, self.state[:, i])
                self._poses.append({n: plant.EvalBodyPoseInWorld(ctx, b)
                                    for n, b in bodies.items()})
        return self._poses


def _rms(x, axis=None):
    return np.sqrt(np.mean(np.asarray(x) ** 2, axis=axis))


def _none_if_empty(x, f):
    return float(f(x)) if np.size(x) else None


# ---------------------------------------------------------------------------
# Contributors
# ---------------------------------------------------------------------------
def run_metrics(r: RunLogs) -> dict:
    """Run bookkeeping: times, mass, windows, station counters."""
    sim_time = float(r.context.get_time())
    station = r.built.station
    return {
        "scenario_terrain": type(r.scenario.terrain).__name__,
        "sim_time_s": sim_time,
        "wall_time_s": float(r.wall_time_s),
        "real_time_factor": float(sim_time / r.wall_time_s)
        if r.wall_time_s > 0 else None,
        "total_mass_kg": r.mass_kg(),
        "settle_time_s": float(r.settle_time_s),
        "steady_state": bool(r.steady_state),
        "rejected_setpoints": int(station.GetOutputPort(
            "rejected_setpoints").Eval(
                station.GetMyContextFromRoot(r.context))[0]),
    }


def _pelvis_height_and_tilt(r: RunLogs):
    terrain = r.built.info.terrain
    height, tilt = [], []
    for poses in r.body_poses():
        p = poses[cv.PELVIS_BODY].translation()
        height.append(p[2] - terrain.height_at(p[0], p[1]))
        z_torso = poses[cv.TORSO_BODY].rotation().matrix()[2, 2]
        tilt.append(math.acos(float(np.clip(z_torso, -1.0, 1.0))))
    return np.asarray(height), np.asarray(tilt)


def fall_metrics(r: RunLogs) -> dict:
    """``fell``, its reason and time; pelvis height over the run."""
    height, tilt = _pelvis_height_and_tilt(r)
    sole = np.vstack([r.contact_row("contact_left"),
                      r.contact_row("contact_right")]) > 0.5
    when, reason = detect_fall(
        r.t, non_foot=r.contact_row("non_foot_contact") > 0.5,
        pelvis_height=height, torso_tilt=tilt, sole_contact=sole,
        config=r.scenario.metrics)
    return {
        "fell": reason is not None,
        "fell_reason": reason,
        "fell_time_s": when,
        "pelvis_height_min_m": _none_if_empty(height, np.min),
        "pelvis_height_max_m": _none_if_empty(height, np.max),
        "pelvis_height_final_m": float(height[-1]) if height.size else None,
        "torso_tilt_max_rad": _none_if_empty(tilt, np.max),
    }


def sole_tilt_metrics(r: RunLogs) -> dict:
    """``stance_sole_tilt_max_rad``: the largest angle from vertical of the
    z axis of a sole that is in contact, over the steady window: a foot
    tipping onto an edge shows here (on level ground)."""
    if not r.steady_state:
        return {"stance_sole_tilt_max_rad": None}
    worst = []
    names = [cv.SOLE_BODIES[f] for f in cv.FEET]
    rows = [r.contact_row(f"contact_{f}") > 0.5 for f in cv.FEET]
    for i, poses in enumerate(r.body_poses()):
        if not r.steady[i]:
            continue
        for k, name in enumerate(names):
            if rows[k][i]:
                z = poses[name].rotation().matrix()[2, 2]
                worst.append(math.acos(float(np.clip(z, -1.0, 1.0))))
    return {"stance_sole_tilt_max_rad": _none_if_empty(worst, np.max)}


def contact_metrics(r: RunLogs) -> dict:
    """Vertical contact force in steady state, against the weight."""
    weight = r.mass_kg() * GRAVITY
    fz = r.contact_row("force_z_n")[r.steady] if r.steady_state else []
    mean = _none_if_empty(fz, np.mean)
    return {
        "contact_force_z_mean_n": mean,
        "contact_force_z_over_weight": mean / weight
        if mean is not None else None,
    }


def _worst_joint(values):
    """(max value, joint name) over the rows of (30, N) ``values``."""
    if not np.size(values):
        return None, None
    per_joint = np.max(values, axis=1)
    j = int(np.argmax(per_joint))
    return float(per_joint[j]), cv.CONTROLLED_JOINTS[j]


def torque_metrics(r: RunLogs) -> dict:
    """Joint torque (the station's joint_torque_estimated) against the
    effort limits: steady state with the joint named, and landing."""
    log = r.built.loggers["torque"].FindLog(r.context)
    t, tau = log.sample_times(), log.data()
    ratio = np.abs(tau) / r.built.info.joint_map.effort[:, None]
    steady = t >= r.settle_time_s
    value, joint = (_worst_joint(ratio[:, steady]) if r.steady_state
                    else (None, None))
    landing, _ = _worst_joint(ratio[:, ~steady])
    return {"max_torque_ratio": value, "max_torque_joint": joint,
            "max_torque_ratio_landing": landing}


def joint_velocity_metrics(r: RunLogs) -> dict:
    """Steady-state RMS of each joint's true velocity: the largest."""
    plant = r.plant
    v = r.state[plant.num_positions() + r.built.info.joint_map.v_index]
    if not r.steady_state:
        return {"joint_velocity_rms_max_rad_s": None,
                "joint_velocity_rms_max_joint": None}
    rms = _rms(v[:, r.steady], axis=1)
    j = int(np.argmax(rms))
    return {"joint_velocity_rms_max_rad_s": float(rms[j]),
            "joint_velocity_rms_max_joint": cv.CONTROLLED_JOINTS[j]}


def _find(diagram, name):
    try:
        return diagram.GetSubsystemByName(name)
    except RuntimeError:
        return None


def _qp_metrics(r: RunLogs, log_status, wbc) -> dict:
    """QP solve times and status counts, one entry per controller tick.

    The status logger samples at the controller period from t = 0, where
    no tick has run yet; samples are kept only when the tick counter
    (status[3]) moved, so the counts sum to ``qp_ticks``."""
    from thor_drake.control.wbc import STATUS_OK

    status = log_status.FindLog(r.context).data()
    final = wbc.GetOutputPort("solve_status").Eval(
        wbc.GetMyContextFromRoot(r.context))
    ticks = int(final[3])
    if status.size:
        counter = status[3]
        new = np.diff(np.concatenate([[0.0], counter])) > 0
        status = status[:, new]
        # The last tick may have run after the last sample.
        last_logged = int(counter[-1])
        if ticks > last_logged:
            status = np.hstack([status, final[:, None]])
    codes = status[0].astype(int) if status.size else np.array([], int)
    ms = status[1][codes == STATUS_OK] if status.size else np.array([])
    return {
        "qp_solve_ms_median": _none_if_empty(ms, np.median),
        "qp_solve_ms_p99": _none_if_empty(
            ms, lambda x: np.percentile(x, 99)),
        "qp_failures": int(final[2]),
        "qp_ticks": ticks,
        "qp_status_counts": {str(c): int(np.sum(codes == c))
                             for c in np.unique(codes)},
    }


def true_dcm(plant, robot, state, t, t_log, omega_log, *,
             fallback_omega=None):
    """The true DCM x + xdot / omega (3, N) of the state samples ``state``
    at times ``t``, with omega the controller's (``omega_log`` at
    ``t_log``, held: the last value at or before each sample).  Samples
    before the log or with omega <= 0 get ``fallback_omega``, or NaN
    without one."""
    ctx = plant.CreateDefaultContext()
    out = np.full((3, len(t)), np.nan)
    for i in range(len(t)):
        j = np.searchsorted(t_log, t[i], side="right") - 1
        omega = omega_log[j] if j >= 0 else 0.0
        if not omega > 0:
            if fallback_omega is None:
                continue
            omega = fallback_omega
        plant.SetPositionsAndVelocities(ctx, state[:, i])
        out[:, i] = (plant.CalcCenterOfMassPositionInWorld(ctx, [robot])
                     + plant.CalcCenterOfMassTranslationalVelocityInWorld(
                         ctx, [robot]) / omega)
    return out


def _dcm_errors(r: RunLogs, wlog):
    """(times, |e|, |e_xy|) of the DCM error against the true state."""
    tw, W = wlog.sample_times(), wlog.data()
    xi = true_dcm(r.plant, r.built.info.robot_instance, r.state, r.t, tw,
                  W[14])
    ok = np.isfinite(xi[0])
    j = np.searchsorted(tw, r.t[ok], side="right") - 1
    e = xi[:, ok] - W[0:3, j]
    return (r.t[ok], np.linalg.norm(e, axis=0),
            np.linalg.norm(e[0:2], axis=0))


def _cop_margin(r: RunLogs):
    """Smallest distance of the F/T-measured CoP inside the support
    polygon in steady state (m); None without samples."""
    from thor_drake.control.wbc import SOLE_CORNERS

    if not r.steady_state:
        return None
    wl = r.built.loggers["wrench_left"].FindLog(r.context)
    wr = r.built.loggers["wrench_right"].FindLog(r.context)
    tf = wl.sample_times()
    poses = r.body_poses()
    weight = r.mass_kg() * GRAVITY
    Wl, Wr = wl.data(), wr.data()
    margins = []
    for i in range(len(tf)):
        if tf[i] < r.settle_time_s:
            continue
        k = min(np.searchsorted(r.t, tf[i]), len(poses) - 1)
        wrenches = (Wl[:, i], Wr[:, i])
        fz = np.array([w[5] for w in wrenches])
        if fz.sum() < 0.5 * weight:
            continue
        active = fz > 20.0
        num = np.zeros(2)
        verts = []
        for f, foot in enumerate(cv.FEET):
            if not active[f]:
                continue
            Xs = poses[k][cv.SOLE_BODIES[foot]]
            p = Xs.multiply(foot_cop(wrenches[f]))
            num += fz[f] * p[0:2]
            c = Xs.multiply(SOLE_CORNERS)
            verts += list(c[0:2].T)
        cop = num / fz[active].sum()
        margins.append(signed_distance_to_polygon(cop, verts))
    return float(np.min(margins)) if margins else None


def controller_metrics(r: RunLogs) -> dict:
    """The Chapter 3 metrics of a run with the whole-body controller;
    {} without one.  DCM error against the true state (cheat), CoP from
    the F/T-measured wrenches."""
    d = r.built.diagram
    log_status = _find(d, "log_wbc_status")
    if log_status is None:
        return {}
    out = _qp_metrics(r, log_status, _find(d, "wbc"))
    err_t, err, err_xy = _dcm_errors(
        r, _find(d, "log_wbc").FindLog(r.context))
    steady = err_t >= r.settle_time_s
    if r.steady_state and steady.any():
        out["dcm_error_rms_m"] = float(_rms(err[steady]))
        out["dcm_error_max_m"] = float(np.max(err[steady]))
        out["dcm_error_xy_rms_m"] = float(_rms(err_xy[steady]))
        out["dcm_error_final_m"] = float(err[-1])
    else:
        for key in ("dcm_error_rms_m", "dcm_error_max_m",
                    "dcm_error_xy_rms_m", "dcm_error_final_m"):
            out[key] = None
    s = r.scenario
    if s.push is not None and err.size:
        end = s.push.time_s + s.push.duration_s
        after = err_t >= s.push.time_s
        big = after & (err > 0.01)
        out["push_impulse_ns"] = float(np.linalg.norm(s.push.force_n)
                                       * s.push.duration_s)
        out["dcm_error_push_max_m"] = float(np.max(err[after])) \
            if after.any() else None
        out["dcm_recovery_time_s"] = (float(max(err_t[big].max() - end,
                                                0.0)) if big.any()
                                      else 0.0)
        out["dcm_recovered"] = bool(after.any() and err_t[-1] > end
                                    and err[-1] <= 0.01)
    out["cop_margin_min_m"] = _cop_margin(r)
    return out


#: The metric contributors compute_metrics merges, in order.
def walk_metrics(r: RunLogs) -> dict:
    """The walk metrics of the step behaviour ({} without one):
    :func:`thor_drake.control.walk_metrics.walk_metrics`."""
    from thor_drake.control.walk_metrics import walk_metrics as _walk

    return _walk(r)


def bus_metrics(r: RunLogs) -> dict:
    """``bus_frames_dropped``: :func:`thor_drake.actuation.bus.bus_metrics`.
    """
    from thor_drake.actuation.bus import bus_metrics as _bus

    return _bus(r.built, r.context)


def rating_metrics(r: RunLogs) -> dict:
    """Time above the actuators' continuous rating:
    :func:`thor_drake.actuation.ratings.rating_metrics`."""
    from thor_drake.actuation.ratings import rating_metrics as _ratings

    return _ratings(r.built, r.context)


CONTRIBUTORS: list[Callable[[RunLogs], dict]] = [
    run_metrics, fall_metrics, contact_metrics, sole_tilt_metrics,
    torque_metrics,
    joint_velocity_metrics, controller_metrics, bus_metrics, rating_metrics,
    walk_metrics]


def run_logs(built, root_context, wall_time_s: float) -> RunLogs:
    """Collects the loggers of a finished run into a RunLogs."""
    m = built.scenario.metrics
    xs = built.loggers["state"].FindLog(root_context)
    cs = built.loggers["contact"].FindLog(root_context)
    t = xs.sample_times()
    if cs.sample_times().shape != t.shape:
        raise RuntimeError("state and contact loggers are not aligned")
    sim_time = root_context.get_time()
    return RunLogs(
        built=built, context=root_context, wall_time_s=wall_time_s,
        t=t, state=xs.data(), contact=cs.data(),
        settle_time_s=m.settle_time_s,
        steady_state=bool(sim_time > 0 and np.count_nonzero(
            t >= m.settle_time_s) >= 2))


def compute_metrics(built, root_context, wall_time_s: float,
                    contributors=None) -> dict:
    """Metrics over the logged run (docs/metrics.md).

    Args:
        built: the BuiltDiagram that ran.
        root_context: its root context after the run.
        wall_time_s: wall-clock time of the simulation (s).
        contributors: the ``(RunLogs) -> dict`` functions to merge;
            default :data:`CONTRIBUTORS`.
    """
    logs = run_logs(built, root_context, wall_time_s)
    metrics = {}
    for contribute in (CONTRIBUTORS if contributors is None
                       else contributors):
        metrics.update(contribute(logs))
    return metrics
