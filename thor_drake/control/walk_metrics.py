"""Metrics of a walk (the step behaviour), added to a run's metrics.

Every figure is taken from the run's logs; the true state and the true
contact forces (cheat ports) are used for metrics only.

=========================== ===== ===========================================
name                        unit  definition
=========================== ===== ===========================================
steps_planned               --    steps in the plan
steps_completed             --    steps that ended in a detected touchdown
distance_m                  m     true pelvis xy travel, start to end
final_position_error_m      m     true pelvis xy at the end against the
                                  midpoint of the plan's final stance
foothold_error_max_m        m     largest xy distance of a landed foot
                                  (estimated) from its planned foothold
cop_error_rms_m, _max_m     m     F/T CoP (the sole's weight below the
                                  sensor added back) against the plan's
                                  eCMP, where the feet carry > 100 N, after
                                  the walk starts (Fig. 3.12)
foot_force_error_rms_n      N     optimized (QP) against measured (F/T)
                                  foot force, norm of the difference per
                                  loaded foot, RMS after the walk starts
                                  (Fig. 3.10)
touchdown_latency_ms_max,   ms    from the first true contact force above
touchdown_latency_ms_mean         5 N after the end of the sole's last
                                  flight (50 ms or more below 0.5 N)
                                  before the detected touchdown (contact
                                  results, 1 kHz) to that detection
touchdowns_before_contact   --    detections with no true contact force
                                  above 0.5 N since that flight (a
                                  latency is negative when the detection
                                  came between 0.5 and 5 N)
early_touchdowns,           --    touchdowns more than
late_touchdowns                   ``touchdown_on_time_s`` before/after the
                                  planned time (a late one past the limit
                                  ends the walk)
swing_collisions            --    contacts of a swinging sole with the
                                  terrain (true contact flag, contact
                                  results, 1 kHz) that begin after its
                                  lift-off (the first 50 ms in the air)
                                  and before the touchdown window (from
                                  the first instant the true sole is
                                  within 2 cm of its planned foothold in
                                  xy); per step and summed
estimator_drift_m           m     estimated against true pelvis position at
                                  the end
torque_saturation_ticks     --    controller ticks with any joint torque
                                  command at its effort limit
leg_joint_limit_margin_     deg   smallest distance of any leg joint (true
min_deg, _joint                   state) from its hard position limit over
                                  the run, and that joint
toe_offs                    --    double supports whose trailing foot
                                  pivoted onto its toe (the reactive
                                  toe-off, Sec. 3.5.2); per step its time
                                  and trigger in ``steps``
behavior_update_ms_median,  ms    wall time of the step behaviour's periodic
_p99                              update (median, 99th percentile): with
                                  ``replan: every_tick`` it holds a DCM plan
                                  per tick
step_adjustments            --    steps whose foothold the step
                                  adjustment moved (``step_adjustment``);
                                  per step the foothold aimed at
                                  (``adjusted_foothold``) and each
                                  adjustment with its reason in ``steps``
steps                       --    per step: planned and actual touchdown
                                  times, foothold, foothold error, true
                                  contact time, detection latency, kind
=========================== ===== ===========================================
"""

import numpy as np

from thor_drake import conventions as cv

GRAVITY = 9.81
#: A foot counts in the CoP and force figures when it carries more (N).
LOADED_FOOT_N = 20.0
#: The CoP figure uses samples where the feet carry more than this (N).
COP_MIN_LOAD_N = 100.0
#: True contact force that marks a touchdown (N).
TRUE_CONTACT_N = 5.0
#: True contact force below which a lifted sole counts as in the air (N).
AIRBORNE_N = 0.5
#: A flight: the sole in the air for at least this long (s).
FLIGHT_S = 0.05
#: The touchdown window opens when the true sole is this close to its
#: planned foothold in xy (m): the footholds of a block walk keep 4 cm
#: from the block edges, so a toe this short of its foothold is still
#: 2 cm clear of the face it steps onto.
TOUCHDOWN_XY_M = 0.02


def _find(diagram, name):
    try:
        return diagram.GetSubsystemByName(name)
    except RuntimeError:
        return None


def sole_load_below_sensor(plant, robot):
    """(mass, CoM in the sole frame) of each sole body below the F/T
    sensor."""
    out = []
    ctx = plant.CreateDefaultContext()
    for f in cv.FEET:
        body = plant.GetBodyByName(cv.SOLE_BODIES[f], robot)
        sp = body.CalcSpatialInertiaInBodyFrame(ctx)
        out.append((float(sp.get_mass()), np.asarray(sp.get_com())))
    return out


def ground_wrench(wrench, mass, com):
    """The ground's wrench on the sole at the sensor ([torque; force], sole
    frame) from the sensor's: the sole's weight below the sensor added
    back (static sole, level ground)."""
    w = np.array(wrench, float)
    weight = np.array([0.0, 0.0, mass * GRAVITY])
    w[3:6] += weight
    w[0:3] += np.cross(com, weight)
    return w


def measured_cop(wrenches, X_soles, load):
    """(CoP xy or None, total normal force, ground wrenches) of the feet
    from their sensor wrenches (the sole's weight below the sensor added
    back, :func:`ground_wrench`): the CoP of the feet that carry more than
    :data:`LOADED_FOOT_N`, in world xy, on the sole bottoms.

    Args:
        wrenches: the two sensor wrenches [torque; force] (left, right).
        X_soles: the two sole bodies' world poses (RigidTransform).
        load: :func:`sole_load_below_sensor` of the plant.
    """
    from thor_drake.metrics import foot_cop
    from thor_drake.model import SOLE_DEPTH

    num, fz = np.zeros(2), 0.0
    ground = []
    for k in range(2):
        w = ground_wrench(wrenches[k], *load[k])
        ground.append(w)
        if w[5] > LOADED_FOOT_N:
            num += w[5] * X_soles[k].multiply(foot_cop(w, SOLE_DEPTH))[0:2]
            fz += w[5]
    return (num / fz if fz > 0 else None), fz, ground


def last_flight_end(t, airborne) -> float:
    """End time of the last run of ``airborne`` samples that lasts at least
    :data:`FLIGHT_S`; inf if there is none."""
    a = np.concatenate([[False], np.asarray(airborne, bool), [False]])
    edges = np.flatnonzero(np.diff(a.astype(int)))
    starts, ends = edges[::2], edges[1::2] - 1
    for s, e in zip(starts[::-1], ends[::-1]):
        if t[e] - t[s] >= FLIGHT_S:
            return float(t[e])
    return np.inf


def first_flight_start(t, airborne) -> float:
    """Start time of the first run of ``airborne`` samples that lasts at
    least :data:`FLIGHT_S`; inf if there is none."""
    a = np.concatenate([[False], np.asarray(airborne, bool), [False]])
    edges = np.flatnonzero(np.diff(a.astype(int)))
    for s, e in zip(edges[::2], edges[1::2] - 1):
        if t[e] - t[s] >= FLIGHT_S:
            return float(t[s])
    return np.inf


def contact_onsets(t, touching, t_from, t_to) -> int:
    """Contact episodes (rising edges of ``touching``) that begin in
    (``t_from``, ``t_to``)."""
    c = np.asarray(touching, bool)
    rise = np.flatnonzero(c[1:] & ~c[:-1]) + 1
    tr = np.asarray(t)[rise]
    return int(np.sum((tr > t_from) & (tr < t_to)))


def swing_collisions(steps, tf, touching, t_pose, p_soles, t_end):
    """Per step (adds ``swing_collisions`` to each entry) and in total:
    contacts of the swinging sole with the terrain before its touchdown
    window (module docstring).

    Args:
        steps: the step log entries (dicts, changed in place).
        tf: (N) contact sample times (s); touching: (2, N) bool, each
            sole in contact with the terrain.
        t_pose: (M) pose sample times (s); p_soles: (2, M, 2) true sole
            xy (m).
        t_end: end of the run (s), for a step without a touchdown.
    """
    total = 0
    for e in steps:
        k = cv.FEET.index(e["foot"])
        t1 = e["touchdown_s"] if e.get("touchdown_s") is not None \
            else t_end
        swing = (tf >= e["lift_off_s"]) & (tf <= t1)
        t_free = first_flight_start(tf, swing & ~touching[k])
        near = np.linalg.norm(p_soles[k] - np.asarray(
            e["planned_foothold"][0:2]), axis=1) <= TOUCHDOWN_XY_M
        near &= (t_pose > t_free) & (t_pose <= t1)
        t_win = float(t_pose[np.argmax(near)]) if near.any() else t1
        n = contact_onsets(tf, touching[k], t_free, min(t_win, t1))
        e["swing_collisions"] = n
        total += n
    return total


def leg_joint_limit_margin(joint_map, state):
    """(smallest distance in degrees of a leg joint from its hard position
    limit over the samples of ``state`` (the plant's [q; v] per column),
    that joint's name); (None, None) without samples."""
    if state.shape[1] == 0:
        return None, None
    legs = [i for i, n in enumerate(joint_map.names) if n in cv.LEG_JOINTS]
    q = state[joint_map.q_index[legs]]
    lo = joint_map.lower[legs][:, None]
    hi = joint_map.upper[legs][:, None]
    d = np.minimum(q - lo, hi - q).min(axis=1)
    i = int(np.argmin(d))
    return float(np.degrees(d[i])), joint_map.names[legs[i]]


def walk_metrics(r) -> dict:
    """The walk metrics (module docstring) of a run's
    :class:`thor_drake.metrics.RunLogs`; {} without a step behaviour."""
    built, root_context = r.built, r.context
    d = built.diagram
    beh = _find(d, "step_behavior")
    if beh is None:
        return {}
    st = beh.walk_state(root_context)
    plan = beh.plan
    out = {"steps_planned": len(plan.steps)}
    steps = [dict(e) for e in st.log]
    out["steps_completed"] = sum(1 for e in steps
                                 if e.get("touchdown_s") is not None)
    poses = r.body_poses()
    p_start = poses[0][cv.PELVIS_BODY].translation()
    p_end = poses[-1][cv.PELVIS_BODY].translation()
    out["distance_m"] = float(np.linalg.norm(p_end[0:2] - p_start[0:2]))
    fl, fr = plan.final_feet()
    mid = 0.5 * (fl[0:2] + fr[0:2])
    out["final_position_error_m"] = float(np.linalg.norm(p_end[0:2] - mid))
    errs = [e["foothold_error_m"] for e in steps if "foothold_error_m" in e]
    out["foothold_error_max_m"] = float(max(errs)) if errs else None
    # Touchdown latency against the true contact (1 kHz contact log).
    fine = _find(d, "log_contact_fine")
    lat = []
    before = 0
    if fine is not None:
        log = fine.FindLog(root_context)
        tf, F = log.sample_times(), log.data()
        for e in steps:
            k = cv.FEET.index(e["foot"])
            if e.get("touchdown_s") is None:
                continue
            # The contact that was detected: the end of the sole's last
            # true flight (at least FLIGHT_S in the air) between lift-off
            # and the detection, then its first true contact above
            # TRUE_CONTACT_N after that.  (An earlier scuff of the swing
            # foot is a contact of its own; a landing that chatters on and
            # off the ground is one contact.)
            f = F[4 + k]
            swing = (tf >= e["lift_off_s"]) & (tf <= e["touchdown_s"])
            t_air = last_flight_end(tf, swing & (f <= AIRBORNE_N))
            win = (tf > t_air) & (tf <= e["touchdown_s"] + 0.5)
            hit = np.flatnonzero(win & (f > TRUE_CONTACT_N))
            # Detected before any true contact: no true force above
            # AIRBORNE_N between the last airborne sample and the detection.
            touching = (tf > t_air) & (tf <= e["touchdown_s"]) & (
                f > AIRBORNE_N)
            if not touching.any():
                before += 1
            if hit.size:
                t_true = float(tf[hit[0]])
                e["true_contact_s"] = t_true
                # Negative when detected while the true force was still
                # between AIRBORNE_N and TRUE_CONTACT_N.
                e["detection_latency_ms"] = 1e3 * (e["touchdown_s"] - t_true)
                lat.append(e["detection_latency_ms"])
            else:
                e["true_contact_s"] = None
        from thor_drake.station import CONTACT_SUMMARY
        touching = np.vstack([F[CONTACT_SUMMARY.index(f"contact_{f}")]
                              for f in cv.FEET]) > 0.5
        p_soles = np.array([[p[cv.SOLE_BODIES[f]].translation()[0:2]
                             for p in poses] for f in cv.FEET])
        out["swing_collisions"] = swing_collisions(
            steps, tf, touching, np.asarray(r.t), p_soles,
            float(root_context.get_time()))
    out["touchdown_latency_ms_max"] = float(max(lat)) if lat else None
    out["touchdown_latency_ms_mean"] = float(np.mean(lat)) if lat else None
    out["touchdowns_before_contact"] = before
    out["early_touchdowns"] = sum(1 for e in steps if e["kind"] == "early")
    out["late_touchdowns"] = sum(1 for e in steps if e["kind"] == "late")
    out["walk_mode_final"] = st.mode
    out["walk_events"] = [[float(t), str(m)] for t, m in st.events]
    # Estimator drift at the end.
    est = _find(d, "state_estimator")
    if est is not None:
        xe = est.GetOutputPort("state_estimated").Eval(
            est.GetMyContextFromRoot(root_context))
        out["estimator_drift_m"] = float(np.linalg.norm(xe[4:7] - p_end))
    # Torque saturation, CoP and force errors.
    t_walk = beh._cfg.start_time_s
    tau_log = _find(d, "log_wbc_tau")
    if tau_log is not None:
        tau = tau_log.FindLog(root_context).data()
        lim = built.info.joint_map.effort[:, None]
        out["torque_saturation_ticks"] = int(np.sum(np.any(
            np.abs(tau) >= 0.999 * lim, axis=0)))
    out.update(_cop_and_force_errors(r, t_walk))
    margin, joint = leg_joint_limit_margin(built.info.joint_map, r.state)
    out["leg_joint_limit_margin_min_deg"] = margin
    out["leg_joint_limit_margin_joint"] = joint
    out["toe_offs"] = sum(1 for e in steps if e.get("toe_off") is not None)
    ms = np.asarray(beh.update_ms, float)
    out["behavior_update_ms_median"] = float(np.median(ms)) if ms.size \
        else None
    out["behavior_update_ms_p99"] = float(np.percentile(ms, 99)) \
        if ms.size else None
    out["step_adjustments"] = sum(
        1 for e in steps if any("failed" not in a
                                for a in e.get("adjustments") or ()))
    out["steps"] = steps
    return out


def _cop_and_force_errors(r, t_walk):
    built, root_context = r.built, r.context
    d = built.diagram
    ecmp_log = _find(d, "log_ecmp_reference")
    f_log = _find(d, "log_wbc_forces")
    if ecmp_log is None:
        return {}
    le = ecmp_log.FindLog(root_context)
    te, E = le.sample_times(), le.data()
    load = sole_load_below_sensor(built.info.plant,
                                  built.info.robot_instance)
    names = [cv.SOLE_BODIES[f] for f in cv.FEET]
    wl = built.loggers["wrench_left"].FindLog(root_context)
    wr = built.loggers["wrench_right"].FindLog(root_context)
    tw = wl.sample_times()
    W = (wl.data(), wr.data())
    if f_log is not None:
        lf = f_log.FindLog(root_context)
        tq, Fq = lf.sample_times(), lf.data()
    cop_err, f_err = [], []
    for i, poses in enumerate(r.body_poses()):
        t = r.t[i]
        if t < t_walk:
            continue
        j = min(np.searchsorted(tw, t), len(tw) - 1)
        X_soles = [poses[n] for n in names]
        cop, fz_tot, ground = measured_cop((W[0][:, j], W[1][:, j]),
                                           X_soles, load)
        if f_log is not None:
            q = min(max(np.searchsorted(tq, t, side="right") - 1, 0),
                    len(tq) - 1)
            for k in range(2):
                if ground[k][5] > LOADED_FOOT_N:
                    f_opt = Fq[12 * k:12 * k + 12, q].reshape(4, 3).sum(0)
                    f_meas = X_soles[k].rotation().multiply(ground[k][3:6])
                    f_err.append(np.linalg.norm(f_opt - f_meas))
        if fz_tot > COP_MIN_LOAD_N:
            m = min(max(np.searchsorted(te, t, side="right") - 1, 0),
                    len(te) - 1)
            cop_err.append(np.linalg.norm(cop - E[0:2, m]))
    out = {}
    if cop_err:
        c = np.asarray(cop_err)
        out["cop_error_rms_m"] = float(np.sqrt(np.mean(c ** 2)))
        out["cop_error_max_m"] = float(c.max())
    else:
        out["cop_error_rms_m"] = out["cop_error_max_m"] = None
    out["foot_force_error_rms_n"] = (float(np.sqrt(np.mean(np.square(
        f_err)))) if f_err else None)
    return out
