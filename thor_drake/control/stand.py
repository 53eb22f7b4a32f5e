"""The stand behaviour (Sec. 3.5.1) and the whole-body controller recipe.

Double support: the DCM reference sits above the centre of the support
polygon (the two sole centres), at ``com_height_m`` above the ground.

Single support (``mode: single``), a time schedule on top of double
support:

1. ``shift_start_s`` -> ``shift_end_s``: the DCM reference moves by a
   minimum-jerk quintic from the polygon centre to the centre of the
   support sole (the right foot by default).
2. ``unload_start_s`` -> ``unload_end_s``: the swing foot's contact weight
   ramps 1 -> 0, capping its contact forces (rho upper bounds) so the load
   moves to the support foot without a jump; at 0 its corners leave the QP
   (bounded to zero) and the swing-foot task takes over.
3. ``unload_end_s`` -> ``lift_end_s``: the swing sole rises
   ``lift_height_m`` by a minimum-jerk quintic (Sec. 3.5.1), then holds.

The references are a function of time and of the start pose only (the
robot's map origin: the initial ``xy``/``yaw`` and ground height, the same
assumption the estimator starts from), so the behaviour has no input and
no algebraic loop.

The controller recipe that wires estimator -> behaviour -> WBC to the
station is :func:`thor_drake.control.controller.add_whole_body_controller`.
"""

import dataclasses as dc
import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from thor_drake import conventions as cv
from thor_drake.control import tasks
from thor_drake.errors import ThorInputError

GRAVITY = 9.81


@dc.dataclass
class Stand:
    """The stand behaviour (``behavior: !Stand {...}``).

    Attributes:
        mode: "double" (balance on both feet) or "single" (shift, unload
            and lift the other foot, then balance on ``support_foot``).
        support_foot: "right" or "left" (single support).
        com_height_m: DCM/CoM reference height above the ground (m); the
            nominal crouch puts the CoM at 0.80 m (Sec. 4.6).
        shift_start_s, shift_end_s: DCM shift over the support sole (s).
        unload_start_s, unload_end_s: swing-foot contact weight ramp (s).
        lift_end_s: the swing sole reaches ``lift_height_m`` (s).
        lift_height_m: swing sole lift (m).
    """
    mode: str = "double"
    support_foot: str = "right"
    com_height_m: float = 0.80
    shift_start_s: float = 0.5
    shift_end_s: float = 2.0
    unload_start_s: float = 1.8
    unload_end_s: float = 2.2
    lift_end_s: float = 3.0
    lift_height_m: float = 0.05


#: Former name, kept for existing code.
StandConfig = Stand


def validate_stand(s: Stand) -> Stand:
    if s.mode not in ("double", "single"):
        raise ThorInputError("controller.behavior.mode must be 'double' or "
                             f"'single', got {s.mode!r}")
    if s.support_foot not in cv.FEET:
        raise ThorInputError("controller.behavior.support_foot must be 'left' "
                             f"or 'right', got {s.support_foot!r}")
    if not (s.com_height_m > 0.3):
        raise ThorInputError("controller.behavior.com_height_m must be > 0.3")
    if not (0 <= s.shift_start_s <= s.shift_end_s
            and s.unload_start_s <= s.unload_end_s <= s.lift_end_s
            and s.shift_start_s <= s.unload_start_s):
        raise ThorInputError(
            "controller.behavior: need 0 <= shift_start_s <= shift_end_s, "
            "shift_start_s <= unload_start_s <= unload_end_s <= lift_end_s")
    if not (0 <= s.lift_height_m < 0.3):
        raise ThorInputError("controller.behavior.lift_height_m must be in "
                             "[0, 0.3)")
    return s


from thor_drake.model import initial_foot_poses, sole_center  # noqa: E402,F401


class StandBehavior(LeafSystem):
    """Support state and task references of the stand behaviour.

    .. pydrake_system::

        name: StandBehavior
        output_ports:
        - task_references   (abstract TaskReferences)
        - support_state     (2, contact weights [left, right])
        - dcm_reference     (3)
    """

    def __init__(self, *, config: Stand, foot_poses, pelvis_R,
                 q_reference, ground_height=0.0):
        super().__init__()
        validate_stand(config)
        self._cfg = config
        self._feet = foot_poses
        self._pelvis_R = np.asarray(pelvis_R)
        self._q = np.asarray(q_reference, float)
        self._ground = float(ground_height)
        self._omega = math.sqrt(GRAVITY / config.com_height_m)
        centres = [sole_center(*f) for f in foot_poses]
        self._c_double = 0.5 * (centres[0] + centres[1])
        self._support = cv.FEET.index(config.support_foot)
        self._c_single = centres[self._support]
        self.DeclareAbstractOutputPort(
            "task_references", lambda: AbstractValue.Make(self.references(
                0.0)), self._calc_refs,
            prerequisites_of_calc={self.time_ticket()})
        self.DeclareVectorOutputPort(
            "support_state", 2,
            lambda c, o: o.SetFromVector(self.support(c.get_time())),
            prerequisites_of_calc={self.time_ticket()})
        self.DeclareVectorOutputPort(
            "dcm_reference", 3,
            lambda c, o: o.SetFromVector(self.references(
                c.get_time()).dcm),
            prerequisites_of_calc={self.time_ticket()})

    def _calc_refs(self, context, output):
        output.set_value(self.references(context.get_time()))

    def support(self, t: float) -> np.ndarray:
        s = self._cfg
        w = np.ones(2)
        if s.mode == "single":
            swing = 1 - self._support
            if t >= s.unload_end_s:
                w[swing] = 0.0
            elif t > s.unload_start_s:
                w[swing] = (s.unload_end_s - t) / (s.unload_end_s
                                                   - s.unload_start_s)
        return w

    def references(self, t: float) -> tasks.TaskReferences:
        s = self._cfg
        z = self._ground + s.com_height_m
        c0 = self._c_double.copy()
        c0[2] = z
        if s.mode == "single":
            c1 = self._c_single.copy()
            c1[2] = z
            dcm, dcm_dot, _ = tasks.min_jerk(t, s.shift_start_s,
                                             s.shift_end_s, c0, c1)
        else:
            dcm, dcm_dot = c0, np.zeros(3)
        fp = np.array([f[1] for f in self._feet])
        fv = np.zeros((2, 3))
        fa = np.zeros((2, 3))
        if s.mode == "single":
            swing = 1 - self._support
            p1 = fp[swing] + np.array([0.0, 0.0, s.lift_height_m])
            fp[swing], fv[swing], fa[swing] = tasks.min_jerk(
                t, s.unload_end_s, s.lift_end_s, fp[swing], p1)
        n = cv.NUM_CONTROLLED
        z3 = np.zeros(3)
        return tasks.TaskReferences(
            support=self.support(t), dcm=dcm, dcm_dot=dcm_dot,
            omega=self._omega, omega_dot=0.0, foot_p=fp, foot_v=fv,
            foot_a=fa, foot_R=np.array([f[0] for f in self._feet]),
            foot_w=np.zeros((2, 3)), foot_wd=np.zeros((2, 3)),
            pelvis_R=self._pelvis_R, pelvis_w=z3, pelvis_wd=z3,
            q=self._q, qd=np.zeros(n), qdd=np.zeros(n))


# ---------------------------------------------------------------------------
# Metrics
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
    # Outside: distance to the polygon (nearest edge segment).
    best = np.inf
    V = pts[hull.vertices]
    for i in range(len(V)):
        a, b = V[i], V[(i + 1) % len(V)]
        ab = b - a
        s = np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0)
        best = min(best, np.linalg.norm(p - (a + s * ab)))
    return -float(best)


def foot_cop(wrench, depth=0.035):
    """CoP in the sole frame at the sole bottom (z = -depth below the F/T
    sensor) from the measured [torque; force] at the sensor."""
    tx, ty, _, fx, fy, fz = wrench
    return np.array([(-ty - depth * fx) / fz, (tx - depth * fy) / fz,
                     -depth])


def _find(diagram, name):
    try:
        return diagram.GetSubsystemByName(name)
    except RuntimeError:
        return None


def controller_metrics(built, root_context) -> dict:
    """The Chapter 3 metrics of a run with the whole-body controller;
    {} without one.  DCM error against the true state (cheat), CoP from the
    F/T-measured wrenches."""
    from thor_drake.control.wbc import SOLE_CORNERS, STATUS_OK

    d = built.diagram
    log_status = _find(d, "log_wbc_status")
    if log_status is None:
        return {}
    s = built.scenario
    plant = built.info.plant
    robot = built.info.robot_instance
    st = log_status.FindLog(root_context)
    status = st.data()
    wlog = _find(d, "log_wbc").FindLog(root_context)
    out = {}
    ok = status[0] == STATUS_OK
    ms = status[1][ok] if status.size else np.array([])
    out["qp_solve_ms_median"] = float(np.median(ms)) if ms.size else None
    out["qp_solve_ms_p99"] = float(np.percentile(ms, 99)) if ms.size \
        else None
    wbc = _find(d, "wbc")
    final = wbc.GetOutputPort("solve_status").Eval(
        wbc.GetMyContextFromRoot(root_context))
    out["qp_failures"] = int(final[2])
    out["qp_ticks"] = int(final[3])
    codes = status[0].astype(int) if status.size else np.array([], int)
    out["qp_status_counts"] = {str(c): int(np.sum(codes == c))
                               for c in np.unique(codes)}
    # DCM error vs the true state.
    xs = built.loggers["state"].FindLog(root_context)
    t = xs.sample_times()
    X = xs.data()
    ctx = plant.CreateDefaultContext()
    tw = wlog.sample_times()
    W = wlog.data()
    settle = s.metrics.settle_time_s
    err, err_t, err_xy = [], [], []
    soles = [plant.GetBodyByName(cv.SOLE_BODIES[f], robot) for f in cv.FEET]
    X_soles = []
    for i in range(X.shape[1]):
        plant.SetPositionsAndVelocities(ctx, X[:, i])
        X_soles.append([plant.EvalBodyPoseInWorld(ctx, b) for b in soles])
        if not tw.size or t[i] < tw[0]:
            continue
        j = np.searchsorted(tw, t[i], side="right") - 1
        omega = W[14, j]
        if not omega > 0:
            continue
        com = plant.CalcCenterOfMassPositionInWorld(ctx, [robot])
        comd = plant.CalcCenterOfMassTranslationalVelocityInWorld(ctx,
                                                                  [robot])
        e = com + comd / omega - W[0:3, j]
        err.append(np.linalg.norm(e))
        err_xy.append(np.linalg.norm(e[0:2]))
        err_t.append(t[i])
    err, err_t, err_xy = map(np.asarray, (err, err_t, err_xy))
    steady = err_t >= settle
    if steady.any():
        out["dcm_error_rms_m"] = float(np.sqrt(np.mean(err[steady] ** 2)))
        out["dcm_error_max_m"] = float(np.max(err[steady]))
        out["dcm_error_xy_rms_m"] = float(np.sqrt(np.mean(
            err_xy[steady] ** 2)))
        out["dcm_error_final_m"] = float(err[-1])
    else:
        out["dcm_error_rms_m"] = out["dcm_error_max_m"] = None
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
    # CoP from the F/T sensors, inside the support polygon.
    wl = built.loggers["wrench_left"].FindLog(root_context)
    wr = built.loggers["wrench_right"].FindLog(root_context)
    tf = wl.sample_times()
    mass = plant.CalcTotalMass(ctx, [robot])
    margins = []
    Wl, Wr = wl.data(), wr.data()
    for i in range(len(tf)):
        if tf[i] < settle:
            continue
        k = min(np.searchsorted(t, tf[i]), len(X_soles) - 1)
        wrenches = (Wl[:, i], Wr[:, i])
        fz = np.array([w[5] for w in wrenches])
        if fz.sum() < 0.5 * mass * GRAVITY:
            continue
        active = fz > 20.0
        num = np.zeros(2)
        verts = []
        for f in range(2):
            if not active[f]:
                continue
            Xs = X_soles[k][f]
            p = Xs.multiply(foot_cop(wrenches[f]))
            num += fz[f] * p[0:2]
            c = Xs.multiply(SOLE_CORNERS)
            verts += list(c[0:2].T)
        cop = num / fz[active].sum()
        margins.append(signed_distance_to_polygon(cop, verts))
    out["cop_margin_min_m"] = float(np.min(margins)) if margins else None
    return out
