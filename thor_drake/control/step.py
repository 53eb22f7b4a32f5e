"""The step behaviour (Sec. 3.5.2, Fig. 3.4): walking a footstep plan.

States (the Fig. 3.4 state machine, updated at the controller rate):

``standing``
    Before ``start_time_s``: the DCM reference above the centre of the two
    soles, as in the stand behaviour.
``double`` (double support of step i)
    The DCM follows the time-varying DCM plan (Ch. 4) towards the stance
    foot; over the last ``unload_s`` of the phase the swing foot's contact
    weight ramps 1 -> 0 (its contact forces are capped, as in the stand
    behaviour's unloading), so the load moves to the stance foot without a
    jump.  A foot that has just landed ramps its weight up over ``load_s``.
    Reactive toe-off (Sec. 3.5.2): when the trailing foot's measured knee
    or ankle pitch reaches its soft limit, its heel contact points move to
    the toe line, then switch off, and the foot pivots about its toe
    (a pitch reference up to the critical toe pitch, then held); the
    pivoting foot is no anchor of the state estimator (its
    ``support_state`` is 0) and its swing starts from the pivoted pose.
``single`` (swing of step i)
    The swing foot follows :class:`~thor_drake.control.swing.SwingTrajectory`
    from its lift-off pose to the planned foothold; the stance foot carries
    the robot.  Touchdown comes from the swing sole's F/T wrench as the bus
    delivers it (:class:`~thor_drake.control.swing.TouchdownDetector`); an
    early touchdown ends the swing at once and shifts the schedule; a late
    one keeps the foot descending at the touchdown speed until contact or
    ``late_touchdown_limit_m`` below the foothold, where the behaviour
    reports it and goes to ``safe``.
touchdown -> ``double`` of step i + 1
    The landed foot's pose is taken from the estimated state (the state
    estimator latches its contact points at the same time), and the DCM
    plan is recomputed from the estimated DCM over the next
    ``preview_steps`` steps from the footholds actually reached.
``final``
    After the last touchdown the DCM moves (minimum jerk, over the plan's
    ``final_double_support_s``) to the centre of the final stance at the
    plan's CoM height, then stays there: standing.
``safe``
    A failed step (late touchdown beyond the limit, or a plan error at a
    replan): the DCM moves over the stance sole centre and the swing foot
    holds where it is; the walk is over.

The footstep plan is the YAML of ``thor-drake dcm-plan``
(:mod:`thor_drake.planning.footsteps`), given in the robot's start frame
(x forward from the start pose, z up from the ground under it).  Its
initial feet must match the robot's start stance within
``plan_match_tolerance_m``; the DCM plan starts from the actual stance.

Everything the behaviour computes is a function of its state and the time,
so its outputs feed the whole-body controller and the estimator without an
algebraic loop; its transitions act on the tick after they are detected.
"""


import copy
import dataclasses as dc
import math
import time
from pathlib import Path
from typing import Optional

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from thor_drake import conventions as cv
from thor_drake import model
from thor_drake.control import tasks
from thor_drake.control.step_adjustment import (StepLimits,
                                                nearest_in_hull, retarget,
                                                sole_corners,
                                                stance_vrp_shift,
                                                solve_adjustment,
                                                support_margin)
from thor_drake.control.swing import (SwingTrajectory, TouchdownDetector,
                                      _quintic)
from thor_drake.errors import ThorInputError
from thor_drake.planning import dcm as dcm_mod
from thor_drake.planning.footsteps import (SOLE_HALF_WIDTH_M, SOLE_HEEL_X_M,
                                           SOLE_TOE_X_M, FootstepPlan,
                                           foot_point, sole_center,
                                           stance_center)

GRAVITY = 9.81
MODES = ("standing", "double", "single", "final", "safe")
#: When the DCM plan is remade (``Walk.replan``).
REPLAN_MODES = ("touchdown", "every_tick")
#: Fewest in-air samples of the swing sole's normal force for its noise
#: to set the touchdown threshold (Walk.touchdown_noise_factor).
MIN_NOISE_SAMPLES = 10


def white_noise_sd(samples) -> Optional[float]:
    """The standard deviation of the white noise in ``samples`` (one per
    controller tick), or None for fewer than :data:`MIN_NOISE_SAMPLES`:
    the median absolute deviation of the first differences, times 1.4826
    (a normal distribution's MAD to sd) over sqrt(2) (a difference of two
    independent samples).  Differences drop what moves slowly (the swing
    sole's own inertial load: through the SEAs it swings by 5-6 N sd in
    the air, with 1 N of sensor noise), and the median drops the odd
    spike."""
    if len(samples) < MIN_NOISE_SAMPLES:
        return None
    d = np.diff(np.asarray(samples, float))
    mad = float(np.median(np.abs(d - np.median(d))))
    return 1.4826 * mad / math.sqrt(2.0)
#: Toe-off stages of the trailing foot in double support (Sec. 3.5.2).
TOE_NONE, TOE_SHIFTED, TOE_PIVOT, TOE_HELD = 0, 1, 2, 3


@dc.dataclass
class Walk:
    """The step behaviour (``behavior: !Walk {plan: ...}``).

    Attributes:
        plan: footstep plan file (the YAML of ``thor-drake dcm-plan``; in a
            scenario file, relative to that file; on the command line,
            relative to the current directory).
        start_time_s: the first step's double support starts here (s); the
            robot stands before (1 s lets the landing settle).
        preview_steps: steps the DCM plan previews at each replan (Sec.
            4.6 uses 3); 0 plans over the rest of the plan.
        unload_s: the swing foot's weight ramps to zero over this last part
            of each double support (s).
        load_s: a landed foot's weight ramps to one over this (s).
        touchdown_speed_m_s: the swing reference's descent speed at the
            planned touchdown and after it (m/s): 0.075, inside the
            0.05-0.1 m/s of soft-landing walking controllers.
        touchdown_force_low_n: normal force of the swing sole's F/T sensor,
            less its value in the air, above which contact counts when the
            CoP is inside the sole (N).  8 N is 8x the sensor noise (1 N
            RMS; the sole's own inertial load in swing is below 1 N) and
            1.4% of THOR's weight: the compliant swing task (Table 3.1
            gains) presses a landed foot into the ground at some 15 N per
            0.1 s, so a higher threshold adds latency (20 N: 100 ms).
        touchdown_force_high_n: normal force above which contact counts
            without the CoP check (N).
        touchdown_noise_factor: the low threshold is at least this many
            times the white noise of the swing sole's normal force in the
            air (:func:`white_noise_sd`, over the same samples as its
            baseline: the first ``touchdown_min_swing_fraction`` of the
            swing), and the high one at least the low one: a noisier
            sensor raises the threshold instead of firing on noise (a
            constant false-alarm rate detector).  4: a sample above it by
            noise alone has odds of about 3e-5; at the default 1 N of
            noise the 8 N threshold stands (4 x 1 N is below it), while at
            5 N of noise a fixed 8 N fired in mid-swing (docs/robustness.md,
            the faults campaign).  0: the fixed thresholds.
        touchdown_filter_ticks: consecutive controller ticks the contact
            condition must hold (a glitch filter; 2 ticks = 13 ms at 150 Hz).
        touchdown_min_swing_fraction: contact is ignored before this
            fraction of the planned swing (lift-off transients).
        late_touchdown_limit_m: a late swing keeps descending at most this
            far below the planned foothold (m); reaching it ends the walk
            (mode ``safe``).
        touchdown_depth_m: the swing reference reaches this depth below
            the planned foothold at the planned touchdown (m), so a foot
            that tracks it touches the ground shortly before and presses
            into it by the planned time (the compliant swing task builds
            force only from position error).
        swing_xy_fraction: the swing's horizontal motion and yaw finish at
            this fraction of the swing, so the foot comes down vertically.
        swing_lift_fraction: 0 (the default): the swing's horizontal and
            vertical motions overlap, the apex at mid-swing; > 0: the foot
            first rises straight up to the apex over this fraction of the
            swing, then moves horizontally at the apex height, then
            descends (for terrain with edges: cinder blocks, steps).  Must
            be below ``swing_xy_fraction`` by at least 0.1.
        touchdown_on_time_s: a touchdown within this of the planned time is
            on time; earlier is early, later is late (s).  The swing aims
            ``touchdown_depth_m`` below the foothold, so a foot on flat
            ground meets it some 30 ms early.
        early_touchdown_keeps_schedule: a swing that lands before its
            planned touchdown lengthens the coming double support by the
            time it came early, so the next lift-off keeps its planned
            time (True).  Without it the schedule moves forward by that
            much and the replanned DCM reference starts where the DCM
            would be at the planned touchdown: on the grass layer a sole
            that sinks under its load lands the swing 0.13 s early, and
            the DCM plan's MPC then asks for a VRP 6 cm outside the stance
            sole to catch up (docs/walking.md).
        replan_from_stance_ecmp: the DCM plan made at a touchdown starts
            its eCMP at the stance sole's toe point, where the single
            support's eCMP ended (True); False starts it at the centre of
            the new stance, as a walk from standing does.
        plan_match_tolerance_m: largest distance between a plan's initial
            foot and the robot's start foot (m).
        mpc_window_s: the DCM planner's MPC window (s), Sec. 4.5.3.
        toe_off: the reactive toe-off of Sec. 3.5.2 (module docstring):
            True, with the limits below, in every scenario; False only to
            show what the walk does without it.
        toe_off_knee_soft_limit_rad: the trailing leg's measured knee
            pitch at or below which (the knee straightening towards its
            0 rad hard limit) its toe-off starts (rad).  0.61 rad
            (35 deg), measured: the nominal stance is at 62 deg, the
            trailing knee of the 0.175 m hardware gait stays above 45 deg
            in double support, that of the 0.35 m stride (Fig. 4.9)
            straightens to 25-30 deg by lift-off.
        toe_off_ankle_soft_limit_rad: the trailing leg's measured ankle
            pitch at or below which (dorsiflexion, towards the -55 deg
            hard limit) its toe-off starts (rad).  -0.79 rad (-45 deg):
            10 deg from the hard limit, what the QP's joint-range horizon
            (eq. 3.14, 0.15 s) needs at the ankle's double-support rate
            of about 0.5 rad/s; the nominal stance is at -32 deg, both
            strides above stay above -44 deg in double support.
        toe_off_shift_s: after the heel contacts move to the toe line, the
            heel contacts are switched off this much later (s): 2
            controller ticks at 150 Hz, for the QP to move the foot's load
            onto the toe line before the foot may pivot.
        toe_off_max_pitch_rad: critical toe pitch (rad, heel up): a
            pivoting foot is held at it by the swing-foot angular task
            until lift-off.  0.5 rad (29 deg) leaves the ankle pitch its
            plantar-flexion range and keeps the toe line (1 cm inside the
            sole edge) under the foot.
        toe_off_pivot_s: the pivoting foot's pitch reference rises from
            level to ``toe_off_max_pitch_rad`` over this (s, minimum
            jerk).  The QP has no leg-joint task, so a free pivot is set
            by its regularisation alone: measured, the foot flops to the
            critical pitch in 0.12 s and throws the ankle roll onto its
            limit; 0.4 s is most of a 0.5 s double support.
        toe_off_swing_peak_fraction: after a toe-off the swing foot's
            pitch goes on, from the pivot's pitch and rate at lift-off, to
            ``toe_off_max_pitch_rad`` at this fraction of the swing: the
            knee trigger fires late in double support, and a foot
            levelled while it is behind the body dorsiflexes the ankle
            to within 1 deg of its limit (measured on the closing step).
        toe_off_level_fraction: ... then back to level by this fraction
            of the swing: 0.8, the end of the swing's horizontal window
            (``swing_xy_fraction``), so the foot lands flat.
        replan: ``touchdown`` (the default, Sec. 4.6): the DCM plan is
            made at the walk's start and at every touchdown, from the
            estimated DCM.  ``every_tick``: it is also remade at every
            controller tick of a double or single support, from the
            estimated DCM and CoM over the same steps (the time-varying
            plan as an MPC, the continuous replanning the dissertation
            leaves to future work, Ch. 4); not with ``step_adjustment``
            (an input error).  Each replan costs one DCM plan over the
            preview (``preview_steps``; 0, the whole rest of the walk, is
            the dearest), measured in ``behavior_update_ms_*``.
        step_adjustment: when the estimated DCM leaves the reference by
            more than ``step_adjustment_threshold_m`` in single support
            and is outside the stance sole (where its CoP can no longer
            hold it) or the pelvis tilts faster than
            ``step_adjustment_tilt_rate_rad_s``, move the swing's foothold
            and shorten its remaining swing by the DCM-offset step-timing
            QP of
            :mod:`~thor_drake.control.step_adjustment` (Khadiv et al.
            2016): the swing retargets from its current reference, the DCM
            reference becomes the DCM's own evolution about the stance VRP
            towards the new touchdown (about a stance VRP moved so that the
            touchdown DCM lands between the feet), and the steps after it
            move by the same offset.  Off by default (the dissertation has
            none).
        step_adjustment_threshold_m: horizontal DCM error (estimate less
            reference) that triggers an adjustment (m).  0.03: 3.5 times
            the largest error of the unpushed cement walk (8.5 mm), and
            within the 3-5 cm a stance sole's CoP can absorb sideways.
        step_adjustment_min_swing_s: the shortest time an adjustment may
            leave to the touchdown (s); no adjustment once less than this
            remains.  0.4: the swing foot's move to a new foothold.
        step_adjustment_max_forward_m, step_adjustment_max_backward_m:
            the adjusted foothold's range ahead of (behind) the stance
            sole, along it (m).
        step_adjustment_min_width_m, step_adjustment_max_width_m: its
            distance to its own side of the stance sole (m); 0.16 leaves
            2 cm between the 0.14 m wide soles, so the legs never cross.
        step_adjustment_max_m: the most a foothold moves from the planned
            one along each axis (m): the ground around each planned
            foothold is taken to be level at its height this far out.
        step_adjustment_double_support_s: after a touchdown with the
            estimated DCM outside the support polygon of both soles by
            more than the threshold (no double support can stop it), the
            next step's double support is cut to this (s), so it lifts off
            at once; 0.2 leaves the unloading ramp most of its time.
        step_adjustment_tilt_rate_rad_s: an adjustment may also fire
            while the DCM is over the stance sole once the pelvis tilts
            (the horizontal part of its estimated angular velocity) faster
            than this (rad/s): a push at chest height gives the body a
            pitch rate that the stance CoP cannot stop while it also holds
            the DCM (measured: 25 N s backward at 45 % of a swing keeps
            the DCM over the heel and falls by torso tilt without an
            adjustment; with one at this rate it walks on).  1.0: 27
            times the unpushed cement walk's largest (0.037 rad/s).  0:
            the sole test alone.
    """
    plan: str = ""
    start_time_s: float = 1.0
    preview_steps: int = 0
    unload_s: float = 0.3
    load_s: float = 0.1
    touchdown_speed_m_s: float = 0.075
    touchdown_force_low_n: float = 8.0
    touchdown_force_high_n: float = 40.0
    touchdown_noise_factor: float = 4.0
    touchdown_filter_ticks: int = 2
    touchdown_min_swing_fraction: float = 0.5
    late_touchdown_limit_m: float = 0.05
    touchdown_depth_m: float = 0.005
    swing_xy_fraction: float = 0.8
    swing_lift_fraction: float = 0.0
    touchdown_on_time_s: float = 0.1
    early_touchdown_keeps_schedule: bool = True
    replan_from_stance_ecmp: bool = True
    plan_match_tolerance_m: float = 0.03
    mpc_window_s: float = 0.5
    toe_off: bool = True
    toe_off_knee_soft_limit_rad: float = 0.61
    toe_off_ankle_soft_limit_rad: float = -0.79
    toe_off_shift_s: float = 0.013
    toe_off_max_pitch_rad: float = 0.5
    toe_off_pivot_s: float = 0.4
    toe_off_swing_peak_fraction: float = 0.3
    toe_off_level_fraction: float = 0.8
    replan: str = "touchdown"
    step_adjustment: bool = False
    step_adjustment_threshold_m: float = 0.03
    step_adjustment_min_swing_s: float = 0.4
    step_adjustment_max_forward_m: float = 0.45
    step_adjustment_max_backward_m: float = 0.30
    step_adjustment_min_width_m: float = 0.16
    step_adjustment_max_width_m: float = 0.45
    step_adjustment_max_m: float = 0.30
    step_adjustment_double_support_s: float = 0.2
    step_adjustment_tilt_rate_rad_s: float = 1.0


def step_limits(w: Walk):
    """The :class:`~thor_drake.control.step_adjustment.StepLimits` of
    ``w``."""
    return StepLimits(max_forward_m=w.step_adjustment_max_forward_m,
                      max_backward_m=w.step_adjustment_max_backward_m,
                      min_width_m=w.step_adjustment_min_width_m,
                      max_width_m=w.step_adjustment_max_width_m,
                      max_m=w.step_adjustment_max_m)


def validate_walk(w: Walk) -> Walk:
    """Range checks; loads the plan (its errors name the file)."""
    def bad(key, rule, value):
        raise ThorInputError(f"controller.behavior.{key} must be {rule}, "
                             f"got {value!r}")
    if not w.plan:
        raise ThorInputError("controller.behavior.plan: a !Walk needs a "
                             "footstep plan file (e.g. plans/walk.yaml)")
    for key in ("start_time_s", "unload_s", "load_s",
                "late_touchdown_limit_m", "touchdown_depth_m",
                "mpc_window_s", "touchdown_noise_factor"):
        v = getattr(w, key)
        if not (math.isfinite(v) and v >= 0):
            bad(key, ">= 0", v)
    for key in ("touchdown_speed_m_s", "touchdown_force_low_n",
                "touchdown_on_time_s",
                "touchdown_force_high_n", "plan_match_tolerance_m"):
        v = getattr(w, key)
        if not (math.isfinite(v) and v > 0):
            bad(key, "> 0", v)
    if w.touchdown_force_high_n < w.touchdown_force_low_n:
        bad("touchdown_force_high_n", ">= touchdown_force_low_n",
            w.touchdown_force_high_n)
    if not 1 <= w.touchdown_filter_ticks <= 20:
        bad("touchdown_filter_ticks", "in [1, 20]", w.touchdown_filter_ticks)
    if not 0.0 <= w.touchdown_min_swing_fraction < 1.0:
        bad("touchdown_min_swing_fraction", "in [0, 1)",
            w.touchdown_min_swing_fraction)
    if not 0.1 <= w.swing_xy_fraction <= 1.0:
        bad("swing_xy_fraction", "in [0.1, 1]", w.swing_xy_fraction)
    if not (math.isfinite(w.swing_lift_fraction)
            and 0.0 <= w.swing_lift_fraction
            <= w.swing_xy_fraction - 0.1):
        bad("swing_lift_fraction", "in [0, swing_xy_fraction - 0.1]",
            w.swing_lift_fraction)
    for key in ("toe_off_knee_soft_limit_rad",
                "toe_off_ankle_soft_limit_rad"):
        v = getattr(w, key)
        if not math.isfinite(v):
            bad(key, "finite", v)
    if not (math.isfinite(w.toe_off_shift_s) and w.toe_off_shift_s >= 0):
        bad("toe_off_shift_s", ">= 0", w.toe_off_shift_s)
    if not (math.isfinite(w.toe_off_max_pitch_rad)
            and 0 < w.toe_off_max_pitch_rad < 1.2):
        bad("toe_off_max_pitch_rad", "in (0, 1.2)", w.toe_off_max_pitch_rad)
    if not (math.isfinite(w.toe_off_pivot_s) and w.toe_off_pivot_s > 0):
        bad("toe_off_pivot_s", "> 0", w.toe_off_pivot_s)
    if not 0.05 <= w.toe_off_swing_peak_fraction <= 0.9:
        bad("toe_off_swing_peak_fraction", "in [0.05, 0.9]",
            w.toe_off_swing_peak_fraction)
    if not (w.toe_off_swing_peak_fraction + 0.05
            <= w.toe_off_level_fraction <= 1.0):
        bad("toe_off_level_fraction",
            "in [toe_off_swing_peak_fraction + 0.05, 1]",
            w.toe_off_level_fraction)
    if w.replan not in REPLAN_MODES:
        bad("replan", "one of " + ", ".join(REPLAN_MODES), w.replan)
    if w.step_adjustment and w.replan == "every_tick":
        raise ThorInputError(
            "controller.behavior.step_adjustment needs replan: touchdown: "
            "with every_tick the DCM reference starts at the estimate at "
            "every tick, so the adjustment's trigger (the DCM error) "
            "cannot fire (docs/walking.md)")
    for key in ("step_adjustment_threshold_m", "step_adjustment_min_swing_s",
                "step_adjustment_max_forward_m",
                "step_adjustment_max_width_m", "step_adjustment_max_m"):
        v = getattr(w, key)
        if not (math.isfinite(v) and v > 0):
            bad(key, "> 0", v)
    for key in ("step_adjustment_max_backward_m",
                "step_adjustment_min_width_m",
                "step_adjustment_double_support_s",
                "step_adjustment_tilt_rate_rad_s"):
        v = getattr(w, key)
        if not (math.isfinite(v) and v >= 0):
            bad(key, ">= 0", v)
    if not w.step_adjustment_max_width_m > w.step_adjustment_min_width_m:
        bad("step_adjustment_max_width_m", "> step_adjustment_min_width_m",
            w.step_adjustment_max_width_m)
    if w.preview_steps < 0:
        bad("preview_steps", ">= 0", w.preview_steps)
    load_walk_plan(w)      # a missing or invalid plan file fails here
    return w


def load_walk_plan(w: Walk) -> FootstepPlan:
    return FootstepPlan.load(Path(w.plan))


def plan_sole_centers(w: Walk) -> list:
    """World (x, y) of the sole centre at every foothold the plan steps
    onto (not its initial stance): where terrain features such as loose
    stones go "under the footholds of the walking path"."""
    out = []
    for step in load_walk_plan(w).steps:
        x, y, z, yaw = (float(v) for v in step.pose)
        c = model.sole_center(_rz(yaw), np.array([x, y, z]))
        out.append((float(c[0]), float(c[1])))
    return out


def _rz(yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _yaw_of(R):
    return math.atan2(R[1, 0], R[0, 0])


def _ry(pitch):
    c, s = math.cos(pitch), math.sin(pitch)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _pitch_of(R):
    """Pitch of a sole (rad): positive toe down, heel up."""
    return math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))


def transform_plan(plan: FootstepPlan, xy, yaw, ground) -> FootstepPlan:
    """The plan (start frame) in world coordinates."""
    R = _rz(yaw)[0:2, 0:2]
    off = np.asarray(xy, float)

    def tf(pose):
        p = np.asarray(pose, float)
        q = np.empty(4)
        q[0:2] = R @ p[0:2] + off
        q[2] = p[2] + ground
        q[3] = p[3] + yaw
        return q
    steps = tuple(dc.replace(s, pose=tf(s.pose)) for s in plan.steps)
    com = None
    if plan.initial_com is not None:
        c = np.asarray(plan.initial_com, float)
        com = np.concatenate([R @ c[0:2] + off, [c[2] + ground]])
    return dc.replace(plan, initial_left_foot=tf(plan.initial_left_foot),
                      initial_right_foot=tf(plan.initial_right_foot),
                      steps=steps, initial_com=com)


def sub_plan(plan: FootstepPlan, first: int, feet, count: int = 0,
             extend_s: float = 0.0,
             double_support_s: float = None) -> FootstepPlan:
    """Steps ``first`` .. (``first + count``, or the end) of ``plan`` from
    the stance ``feet`` (2 x [x, y, z, yaw], left, right), re-timed so that
    step ``first`` starts at 0 (gaps between steps are kept).  ``extend_s``
    > 0 lengthens step ``first``'s double support (and so the step) by
    that much and delays the later steps by the same.
    ``double_support_s``: step ``first``'s double support instead of the
    plan's, if shorter (its swing is kept; the later steps come as much
    sooner)."""
    steps = plan.steps[first:]
    if count > 0:
        steps = steps[:count]
    last_of_plan = first + len(steps) == len(plan.steps)
    t_shift = steps[0].start_s
    ext = max(float(extend_s), 0.0)
    new = tuple(dc.replace(s, start_s=s.start_s - t_shift
                           + (ext if i else 0.0))
                for i, s in enumerate(steps))
    if double_support_s is not None and ext == 0.0:
        cut = new[0].double_support_s - max(float(double_support_s), 0.0)
        if cut > 0.0:
            s0 = new[0]
            new = (dc.replace(s0, duration_s=s0.duration_s - cut,
                              double_support_s=s0.double_support_s - cut),
                   ) + tuple(dc.replace(s, start_s=s.start_s - cut)
                             for s in new[1:])
    if ext > 0.0:
        s0 = new[0]
        new = (dc.replace(s0, duration_s=s0.duration_s + ext,
                          double_support_s=s0.double_support_s + ext),
               ) + new[1:]
    final_ds = (plan.final_double_support_s if last_of_plan
                else plan.steps[first + len(steps)].double_support_s)
    return dc.replace(plan, initial_left_foot=np.asarray(feet[0], float),
                      initial_right_foot=np.asarray(feet[1], float),
                      steps=new, final_double_support_s=final_ds,
                      initial_com=None,
                      initial_com_velocity=np.zeros(3))


def planned_swing(w: Walk, plan: FootstepPlan, index: int) -> tuple:
    """(lift-off, touchdown) times (s) of step ``index`` of ``plan`` in
    the nominal schedule the behaviour follows: the walk starts at
    ``w.start_time_s``; each step is re-timed by :func:`sub_plan` from
    the start of its double support (the walk's start, then the previous
    touchdown), as at every replan, so it lifts off after its
    ``double_support_s`` and touches down at its ``duration_s``; every
    touchdown on time.  (A later touchdown delays what follows; an early
    one keeps the next lift-off with ``early_touchdown_keeps_schedule``.)
    The times are planned ones: the behaviour acts on its controller
    ticks, up to one tick later."""
    if not 0 <= index < len(plan.steps):
        raise ValueError(f"step {index} is not in the plan")
    feet = (plan.initial_left_foot, plan.initial_right_foot)
    t0 = float(w.start_time_s)
    for i in range(index + 1):
        s0 = sub_plan(plan, i, feet).steps[0]
        lift = t0 + s0.start_s + s0.double_support_s
        touchdown = t0 + s0.start_s + s0.duration_s
        t0 = touchdown
    return lift, touchdown


class WalkState:
    """The behaviour's abstract state.  The DCM trajectory and the swing
    trajectory are never mutated once made, so copies share them."""

    def __init__(self, feet):
        self.mode = "standing"
        self.step = 0              # index into the full plan
        self.feet = np.array(feet, float)   # (2, 4) footholds, world
        self.traj = None           # DcmTrajectory (sub-plan time)
        self.sub = None            # the sub-plan
        self.t0 = 0.0              # absolute time of sub-plan time 0
        self.swing = None          # SwingTrajectory
        self.swing_foot = -1
        self.td_count = 0
        self.base = np.zeros(6)    # swing sole wrench in the air
        self.base_n = 0
        self.base_fz = []          # its normal force, each tick in the air
        self.noise_sd = None       # white-noise sd of that force (N)
        self.t_land = -1.0
        self.land_foot = -1
        self.hold = None           # (t0, t1, dcm0, dcm1) min-jerk hold
        self.hold_foot = None      # swing foot position held in "safe"
        self.log = ()              # per-step dicts
        self.replans = 0
        self.events = ()           # (time, text) of notable events
        # Toe-off of the trailing foot (Sec. 3.5.2): stage TOE_*, when
        # it started, the step's toe-off log, the lift-off pitch of the
        # swing after it.
        self.toe = TOE_NONE
        self.toe_t = 0.0
        self.toe_log = None
        self.swing_pitch = None    # (pitch, rate) at lift-off, or None
        # Step adjustment: the offset of the plan's footholds from the
        # step being swung on (x, y, world), the DCM reference after an
        # adjustment in this swing (t_a, xi_a, u0, omega), the plan's
        # touchdown DCM offset of this step, and this step's adjustments.
        self.shift = np.zeros(2)
        self.e0 = None             # the eCMP start of the current plan
        self.ballistic = None
        self.b_nom = None
        self.adjustments = ()

    def __deepcopy__(self, memo):
        new = copy.copy(self)
        new.feet = self.feet.copy()
        return new


class StepBehavior(LeafSystem):
    """Walks a footstep plan (module docstring).

    .. pydrake_system::

        name: StepBehavior
        input_ports:
        - state_estimated     (73, controller model [q; v])
        - foot_wrench_left    (6, [torque; force] at the F/T sensor)
        - foot_wrench_right   (6)
        output_ports:
        - task_references   (abstract TaskReferences)
        - support_state     (2, contact weights [left, right])
        - dcm_reference     (3)
        - ecmp_reference    (3, the plan's eCMP: the CoP reference)
        - vrp_reference     (3, the plan's VRP, Sec. 4.5)
        - walk_status       (3: [mode index in MODES, step, replans])
    """

    def __init__(self, *, config: Walk, plan: FootstepPlan,
                 controller_model, q_reference, period: float,
                 start_xy=(0.0, 0.0), start_yaw=0.0, ground_height=0.0):
        super().__init__()
        validate_walk(config)
        self._cfg = cfg = config
        self._cm = cm = controller_model
        self._ctx = cm.new_context()
        self._nq = cm.plant.num_positions()
        self._q = np.asarray(q_reference, float)
        self._period = float(period)
        self._ground = float(ground_height)
        feet, R_pelvis = model.initial_foot_poses(
            cm, self._q, ground_height=ground_height, xy=start_xy,
            yaw=start_yaw)
        self._pelvis_R0 = _rz(-start_yaw) @ R_pelvis   # yaw removed
        actual = np.array([np.concatenate([p, [_yaw_of(R)]])
                           for R, p in feet])
        world = transform_plan(plan, start_xy, start_yaw, ground_height)
        for k, (name, pose) in enumerate(
                (("left_foot", world.initial_left_foot),
                 ("right_foot", world.initial_right_foot))):
            err = float(np.linalg.norm(pose[0:2] - actual[k, 0:2]))
            if err > cfg.plan_match_tolerance_m:
                raise ThorInputError(
                    f"{plan.source}: initial.{name} "
                    f"{np.round(np.asarray(plan.initial_left_foot if k == 0 else plan.initial_right_foot), 3).tolist()} "
                    f"is {err:.3f} m from the robot's start foot "
                    f"(start frame {np.round(actual[k, 0:2] - np.asarray(start_xy), 3).tolist()}); "
                    f"tolerance controller.behavior.plan_match_tolerance_m "
                    f"= {cfg.plan_match_tolerance_m} m")
        self.plan = dc.replace(world, initial_left_foot=actual[0],
                               initial_right_foot=actual[1])
        self._planner = dcm_mod.DcmPlannerConfig(
            mpc_window_s=cfg.mpc_window_s)
        # Reject an infeasible plan before the simulation.
        self._nominal = dcm_mod.plan_dcm(self.plan, self._planner)
        self._planner_dt = float(self.plan.dt_s)
        #: Wall time (ms) of each periodic update, for the metrics.
        self.update_ms = []
        self._omega0 = math.sqrt(GRAVITY / self.plan.com_height_m)
        self._detector = TouchdownDetector(
            force_low_n=cfg.touchdown_force_low_n,
            force_high_n=cfg.touchdown_force_high_n,
            filter_ticks=cfg.touchdown_filter_ticks,
            min_swing_fraction=cfg.touchdown_min_swing_fraction,
            sole_x=(SOLE_HEEL_X_M, SOLE_TOE_X_M), sole_y=SOLE_HALF_WIDTH_M,
            depth=model.SOLE_DEPTH)
        # Toe-off: the trailing leg's knee and ankle pitch (port order),
        # and the per-foot reference tuples, built once.
        self._knee = [cv.index_of(f"{f[0]}_knee_pitch") for f in cv.FEET]
        self._ankle = [cv.index_of(f"{f[0]}_ankle_pitch") for f in cv.FEET]
        self._heel_refs = []
        self._hold_refs = []
        for k in range(2):
            def pair(v, k=k):
                out = [tasks.HEEL_ON, tasks.HEEL_ON]
                out[k] = v
                return tuple(out)
            self._heel_refs.append({TOE_SHIFTED: pair(tasks.HEEL_AT_TOE),
                                    TOE_PIVOT: pair(tasks.HEEL_OFF),
                                    TOE_HELD: pair(tasks.HEEL_OFF)})
            self._hold_refs.append((k == 0, k == 1))
        nx = cm.nq + cm.nv
        self._x_in = self.DeclareVectorInputPort("state_estimated", nx)
        self._w_in = [self.DeclareVectorInputPort(f"foot_wrench_{f}", 6)
                      for f in cv.FEET]
        self._state = self.DeclareAbstractState(
            AbstractValue.Make(WalkState(actual)))
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._period, 0.0,
                                                    self._update)
        self.DeclareAbstractOutputPort(
            "task_references",
            lambda: AbstractValue.Make(self._references(
                WalkState(actual), 0.0)),
            self._calc_refs,
            prerequisites_of_calc={self.all_state_ticket(),
                                   self.time_ticket()})
        self.DeclareVectorOutputPort(
            "support_state", 2, self._calc_support,
            prerequisites_of_calc={self.all_state_ticket(),
                                   self.time_ticket()})
        self.DeclareVectorOutputPort(
            "dcm_reference", 3,
            lambda c, o: o.SetFromVector(self._dcm_ref(
                self._get(c), c.get_time())[0]),
            prerequisites_of_calc={self.all_state_ticket(),
                                   self.time_ticket()})
        self.DeclareVectorOutputPort(
            "ecmp_reference", 3,
            lambda c, o: o.SetFromVector(self._ecmp_ref(
                self._get(c), c.get_time())),
            prerequisites_of_calc={self.all_state_ticket(),
                                   self.time_ticket()})
        self.DeclareVectorOutputPort(
            "vrp_reference", 3,
            lambda c, o: o.SetFromVector(self._vrp_ref(
                self._get(c), c.get_time())),
            prerequisites_of_calc={self.all_state_ticket(),
                                   self.time_ticket()})
        self.DeclareVectorOutputPort(
            "walk_status", 3, self._calc_status,
            prerequisites_of_calc={self.all_state_ticket()})

    # -- state access -----------------------------------------------------
    def _get(self, context) -> WalkState:
        return context.get_abstract_state(int(self._state)).get_value()

    def walk_state(self, root_context) -> WalkState:
        """The behaviour's state in the diagram's ``root_context``."""
        return self._get(self.GetMyContextFromRoot(root_context))

    # -- estimated quantities ------------------------------------------------
    def _estimate(self, x):
        p, ctx = self._cm.plant, self._ctx
        p.SetPositionsAndVelocities(ctx, x)
        com = p.CalcCenterOfMassPositionInWorld(ctx)
        comd = p.CalcCenterOfMassTranslationalVelocityInWorld(ctx)
        soles = []
        for k in range(2):
            X = self._cm.sole_frame[k].CalcPoseInWorld(ctx)
            soles.append(np.concatenate([X.translation(),
                                         [_yaw_of(X.rotation().matrix())]]))
        return com, comd, np.array(soles)

    # -- the state machine ------------------------------------------------
    def _replan(self, st: WalkState, t: float, x,
                extend_s: float = 0.0, stance: int = -1,
                double_support_s: float = None,
                from_dcm: bool = False) -> None:
        """A new DCM plan from the estimated DCM over the coming steps
        (the first double support ``extend_s`` longer).  ``stance`` >= 0:
        a touchdown after that foot's single support, so the eCMP plan
        starts where the single support's ended, at its toe point (not at
        the centre of the new stance, which would put the DCM reference
        some 10 cm from the DCM and have the MPC push the VRP to the
        stance sole's outer edge to catch up).  ``from_dcm``: the touchdown
        of an adjusted step, where the DCM is near the new foothold, far
        from the old stance's toe point: the eCMP plan starts at the point
        of the support polygon nearest the DCM."""
        com, comd, _ = self._estimate(x)
        om = self._omega_at(st, t)
        xi = com + comd / om
        e0 = None
        if from_dcm:
            corners = sole_corners(st.feet, SOLE_HEEL_X_M, SOLE_TOE_X_M,
                                   SOLE_HALF_WIDTH_M)
            z = 0.5 * (st.feet[0][2] + st.feet[1][2])
            e0 = np.append(nearest_in_hull(xi[0:2], corners), z)
        elif stance >= 0 and self._cfg.replan_from_stance_ecmp:
            e0 = foot_point(st.feet[stance],
                            self._planner.toe_off_offset_m)
        st.sub = sub_plan(self._plan_of(st), st.step, st.feet,
                          self._cfg.preview_steps, extend_s,
                          double_support_s)
        try:
            st.traj = dcm_mod.plan_dcm(st.sub, self._planner,
                                       initial_dcm=xi, initial_com=com,
                                       initial_com_velocity=comd,
                                       initial_ecmp=e0)
        except ThorInputError as e:
            st.traj = None
            self._go_safe(st, t, f"replan failed: {e}")
            return
        st.t0 = t
        st.e0 = e0
        st.replans += 1

    def _replan_now(self, st: WalkState, t: float, x) -> None:
        """``replan: every_tick``: the DCM plan of the current sub-plan
        remade from the estimated DCM and CoM now (its time origin and
        steps unchanged, so the references go on from here)."""
        if st.traj is None or st.ballistic is not None:
            return
        tau = t - st.t0
        if not tau < st.sub.duration_s - self._planner_dt:
            return
        com, comd, _ = self._estimate(x)
        xi = com + comd / self._omega_at(st, t)
        # The MPC's state is the DCM and its velocity; the velocity's
        # initial value comes from the VRP the last plan has now (eq.
        # 4.10), so the VRP is continuous from tick to tick and the MPC's
        # correction accumulates (with the plan's own VRP there, every
        # tick would start from the uncorrected VRP: measured, the DCM
        # then diverges within a second).
        vrp_now = st.traj.sample(tau)["vrp"]
        try:
            st.traj = dcm_mod.plan_dcm(st.sub, self._planner,
                                       start_time=tau, initial_dcm=xi,
                                       initial_vrp=vrp_now,
                                       initial_com=com,
                                       initial_com_velocity=comd,
                                       initial_ecmp=st.e0)
        except ThorInputError:
            return          # keep the last plan (it is still valid)

    def _plan_of(self, st: WalkState) -> FootstepPlan:
        """The plan with the step adjustments so far: every foothold moved
        by ``st.shift`` (only the steps from ``st.step`` on are used)."""
        if not np.any(st.shift):
            return self.plan
        d = np.array([st.shift[0], st.shift[1], 0.0, 0.0])
        return dc.replace(self.plan, steps=tuple(
            dc.replace(s, pose=np.asarray(s.pose, float) + d)
            for s in self.plan.steps))

    def _adjust(self, st: WalkState, t: float, x) -> None:
        """Step adjustment in single support (``Walk.step_adjustment``):
        when the estimated DCM is more than the threshold from the
        reference and enough of the swing is left, solve the step-timing
        QP from the DCM now and retarget the swing."""
        cfg, sw, k = self._cfg, st.swing, st.swing_foot
        if sw.t1 - t < cfg.step_adjustment_min_swing_s:
            return
        ref = self._dcm_ref(st, t)[0]
        com, comd, _ = self._estimate(x)
        om = self._omega_at(st, t)
        xi = (com + comd / om)[0:2]
        err = xi - ref[0:2]
        if float(np.linalg.norm(err)) < cfg.step_adjustment_threshold_m:
            return
        # While the DCM is over the stance sole its CoP can still hold it:
        # stepping then only makes things worse (measured: a 15 N s push
        # the walk survives without adjustment fell with it).
        sole = sole_corners(st.feet[1 - k], SOLE_HEEL_X_M, SOLE_TOE_X_M,
                            SOLE_HALF_WIDTH_M)
        if support_margin(xi, sole) >= 0.0 and not self._tilting(x):
            return
        if st.b_nom is None:
            # The plan's DCM offset from the foothold at its touchdown.
            s0 = st.sub.steps[0]
            dcm_td = st.traj.sample(s0.start_s + s0.duration_s)["dcm"]
            st.b_nom = np.asarray(dcm_td[0:2] - sw.p1[0:2], float)
        u0 = self._ecmp_ref(st, t)[0:2]
        stance = st.feet[1 - k]
        try:
            adj = solve_adjustment(
                xi=xi, u0=u0, u_nom=sw.p1[0:2], b_nom=st.b_nom, omega=om,
                T_nom=sw.t1 - t, T_min=cfg.step_adjustment_min_swing_s,
                stance_xy=stance[0:2], stance_yaw=stance[3],
                swing_left=(k == 0), limits=step_limits(cfg))
        except ValueError as e:
            if not any(a.get("failed") for a in st.adjustments):
                st.adjustments = st.adjustments + ({
                    "time_s": float(t), "failed": str(e)},)
                st.events = st.events + ((t, f"step {st.step}: no step "
                                          f"adjustment ({e})"),)
            return
        move = adj.u - sw.p1[0:2]
        p1 = np.array([adj.u[0], adj.u[1], sw.p1[2]])
        st.swing = retarget(sw, t, p1, sw.yaw1, t + adj.T)
        v = stance_vrp_shift(xi=xi, u0=u0, u=adj.u, omega=om, T=adj.T,
                             sole=sole)
        st.ballistic = (t, xi.copy(), v, om)
        st.shift = st.shift + move
        st.adjustments = st.adjustments + ({
            "time_s": float(t),
            "reason": f"DCM error {np.linalg.norm(err):.3f} m",
            "dcm_error_m": [float(v) for v in err],
            "foothold_move_m": [float(v) for v in move],
            "swing_left_s": float(adj.T),
            "planned_swing_left_s": float(sw.t1 - t),
            "touchdown_dcm_offset_m": [float(v) for v in adj.b]},)
        st.events = st.events + ((t, f"step {st.step}: foothold moved by "
                                  f"{np.round(move, 3).tolist()} m, "
                                  f"touchdown in {adj.T:.2f} s"),)

    def _tilting(self, x) -> bool:
        """The pelvis's estimated roll/pitch rate is over
        ``step_adjustment_tilt_rate_rad_s`` (never, if that is 0)."""
        thr = self._cfg.step_adjustment_tilt_rate_rad_s
        if not thr > 0.0:
            return False
        w = x[self._nq:self._nq + 2]        # world angular velocity x, y
        return float(np.hypot(w[0], w[1])) > thr

    def _uncapturable(self, st: WalkState, x) -> bool:
        """The estimated DCM is outside the support polygon of both soles
        by more than ``step_adjustment_threshold_m``."""
        com, comd, _ = self._estimate(x)
        xi = com + comd / self._omega0
        corners = sole_corners(st.feet, SOLE_HEEL_X_M, SOLE_TOE_X_M,
                               SOLE_HALF_WIDTH_M)
        return support_margin(xi[0:2], corners) < \
            -self._cfg.step_adjustment_threshold_m

    def _omega_at(self, st, t):
        if st.traj is None:
            return self._omega0
        return st.traj.sample(t - st.t0)["omega"]

    def _go_safe(self, st, t, reason):
        stance = 1 - st.swing_foot if st.mode == "single" else None
        dcm0 = self._dcm_ref(st, t)[0]
        if stance is None:
            target = stance_center(st.feet[0], st.feet[1])
        else:
            target = sole_center(st.feet[stance])
        target = np.array([target[0], target[1], 0.0])
        target[2] = self._ground + self.plan.com_height_m
        if st.swing is not None and st.mode == "single":
            p = st.swing(t)
            st.hold_foot = (p[0], p[3])
        st.hold = (t, t + 1.0, dcm0, target)
        st.mode = "safe"
        st.events = st.events + ((t, reason),)

    def _update(self, context, state):
        w0 = time.perf_counter()
        self._update_state(context, state)
        self.update_ms.append(1e3 * (time.perf_counter() - w0))

    def _update_state(self, context, state):
        st = copy.deepcopy(self._get(context))
        t = context.get_time()
        x = self._x_in.Eval(context)
        cfg = self._cfg
        if not np.all(np.isfinite(x)):
            state.get_mutable_abstract_state(int(self._state)).set_value(st)
            return
        if st.mode == "standing" and t >= cfg.start_time_s - 1e-9:
            st.mode = "double"
            self._replan(st, t, x)
        elif st.mode == "double":
            s0 = st.sub.steps[0]
            if t - st.t0 >= s0.start_s + s0.double_support_s - 1e-9:
                self._lift_off(st, t, x)
            else:
                if cfg.toe_off:
                    self._toe_off(st, t, x, cv.FEET.index(s0.foot))
                if cfg.replan == "every_tick":
                    self._replan_now(st, t, x)
        elif st.mode == "single":
            sw = st.swing
            k = st.swing_foot
            frac = (t - sw.t0) / max(sw.t1 - sw.t0, 1e-9)
            wrench = np.asarray(self._w_in[k].Eval(context), float)
            if frac < cfg.touchdown_min_swing_fraction:
                if np.all(np.isfinite(wrench)):
                    # The sole in the air: its own load on the sensor.
                    n = st.base_n
                    st.base = (n * st.base + wrench) / (n + 1)
                    st.base_n = n + 1
                    st.base_fz.append(float(wrench[5]))
            elif st.noise_sd is None:
                st.noise_sd = white_noise_sd(st.base_fz)
                # Not needed again this swing: the state copied every tick
                # no longer carries it.
                st.base_fz = []
            st.td_count, hit = self._detector.step(
                st.td_count, wrench, frac, st.base,
                low_n=self._touchdown_low_n(st))
            if not hit and cfg.step_adjustment:
                self._adjust(st, t, x)
            if not hit and cfg.replan == "every_tick" and \
                    st.mode == "single":
                self._replan_now(st, t, x)
            if hit:
                self._touchdown(st, t, x)
            elif t > sw.t_limit:
                st.log = st.log + (self._log_entry(st, t, None, "late"),)
                self._go_safe(st, t, f"step {st.step}: no touchdown "
                              f"{cfg.late_touchdown_limit_m} m below the "
                              "planned foothold")
        state.get_mutable_abstract_state(int(self._state)).set_value(st)

    def _sole_pose(self, x, k):
        """(R, p) of sole ``k``'s frame at the estimated state ``x``."""
        p, ctx = self._cm.plant, self._ctx
        p.SetPositionsAndVelocities(ctx, x)
        X = self._cm.sole_frame[k].CalcPoseInWorld(ctx)
        return X.rotation().matrix(), X.translation()

    def _toe_off(self, st, t, x, k):
        """The reactive toe-off of the trailing foot ``k`` in double
        support (Sec. 3.5.2): soft limit -> heel contacts on the toe line
        -> heel contacts off (the foot pivots) -> critical pitch: held."""
        cfg = self._cfg
        if st.toe == TOE_NONE:
            q = x[self._cm.qi]
            knee, ankle = q[self._knee[k]], q[self._ankle[k]]
            trig = ("knee_pitch" if knee <= cfg.toe_off_knee_soft_limit_rad
                    else "ankle_pitch"
                    if ankle <= cfg.toe_off_ankle_soft_limit_rad else None)
            if trig is None:
                return
            st.toe, st.toe_t = TOE_SHIFTED, t
            st.toe_log = {"time_s": float(t), "trigger": trig,
                          "knee_pitch_rad": float(knee),
                          "ankle_pitch_rad": float(ankle),
                          "heel_off_s": None, "held_s": None,
                          "lift_off_pitch_rad": None}
            st.events = st.events + ((t, f"step {st.step}: toe-off "
                                      f"({trig})"),)
        elif st.toe == TOE_SHIFTED:
            if t - st.toe_t >= cfg.toe_off_shift_s - 1e-9:
                st.toe = TOE_PIVOT
                st.toe_log = dict(st.toe_log, heel_off_s=float(t))
        elif st.toe == TOE_PIVOT:
            R, _ = self._sole_pose(x, k)
            if _pitch_of(R) >= cfg.toe_off_max_pitch_rad:
                st.toe = TOE_HELD
                st.toe_log = dict(st.toe_log, held_s=float(t))

    def _lift_off(self, st, t, x=None):
        step = self._plan_of(st).steps[st.step]
        k = cv.FEET.index(step.foot)
        s0 = st.sub.steps[0]
        t1 = st.t0 + s0.start_s + s0.duration_s
        p0 = st.feet[k]
        st.swing_pitch = None
        if st.toe not in (TOE_NONE, TOE_SHIFTED) and x is not None:
            # The swing starts from the pivoted foot: its estimated
            # position, and the pivot's pitch reference (continuous).
            R, p = self._sole_pose(x, k)
            p0 = np.concatenate([p, [p0[3]]])
            th, thd = self._pivot_pitch(st, t)[0:2]
            st.swing_pitch = (th, thd)
            st.toe_log = dict(st.toe_log,
                              lift_off_pitch_rad=float(_pitch_of(R)))
        st.toe = TOE_NONE
        st.swing = SwingTrajectory(
            t0=t, t1=t1, p0=p0[0:3].copy(), p1=step.pose[0:3].copy(),
            yaw0=float(p0[3]), yaw1=float(step.pose[3]),
            apex_m=step.swing_apex_m,
            touchdown_speed=self._cfg.touchdown_speed_m_s,
            late_limit_m=self._cfg.late_touchdown_limit_m,
            xy_fraction=self._cfg.swing_xy_fraction,
            depth_m=self._cfg.touchdown_depth_m,
            lift_fraction=self._cfg.swing_lift_fraction)
        st.swing_foot = k
        st.td_count = 0
        st.base = np.zeros(6)
        st.base_n = 0
        st.base_fz = []
        st.noise_sd = None
        st.mode = "single"

    def _touchdown_low_n(self, st) -> float:
        """The touchdown detector's low threshold (N): the configured one,
        or ``touchdown_noise_factor`` times the swing sole's normal-force
        noise in the air (:func:`white_noise_sd`) if that is higher."""
        low = self._cfg.touchdown_force_low_n
        if st.noise_sd is None or not self._cfg.touchdown_noise_factor > 0:
            return low
        return max(low, self._cfg.touchdown_noise_factor * st.noise_sd)

    def _log_entry(self, st, t, landed, kind):
        step = self.plan.steps[st.step]
        e = {"index": st.step, "foot": step.foot,
             "lift_off_s": float(st.swing.t0),
             "planned_touchdown_s": float(st.swing.t1),
             "touchdown_s": None if landed is None else float(t),
             "planned_foothold": [float(v) for v in step.pose],
             "kind": kind, "toe_off": st.toe_log}
        if self._cfg.step_adjustment:
            # The foothold aimed at (the plan's, moved by the adjustments
            # of this step and the earlier ones), and this step's
            # adjustments with their reasons.
            e["adjusted_foothold"] = (
                [float(v) for v in st.swing.p1[0:2]] + [float(step.pose[2]),
                                                        float(step.pose[3])]
                if st.adjustments or np.any(st.shift) else None)
            e["adjustments"] = list(st.adjustments)
        if landed is not None:
            e["foothold"] = [float(v) for v in landed]
            e["foothold_error_m"] = float(np.linalg.norm(
                landed[0:2] - step.pose[0:2]))
        return e

    def _touchdown(self, st, t, x):
        k = st.swing_foot
        _, _, soles = self._estimate(x)
        landed = soles[k].copy()
        dt = t - st.swing.t1
        tol = self._cfg.touchdown_on_time_s
        kind = "early" if dt < -tol else "late" if dt > tol else "on_time"
        st.log = st.log + (self._log_entry(st, t, landed, kind),)
        adjusted = bool(st.adjustments) and not all(
            a.get("failed") for a in st.adjustments)
        st.toe_log = None
        st.swing_pitch = None
        st.ballistic = None
        st.b_nom = None
        st.adjustments = ()
        st.feet[k] = landed
        st.t_land, st.land_foot = t, k
        st.step += 1
        st.swing = None
        st.swing_foot = -1
        if st.step < len(self.plan.steps):
            st.mode = "double"
            early = -dt if self._cfg.early_touchdown_keeps_schedule else 0.0
            ds = None
            if self._cfg.step_adjustment and self._uncapturable(st, x):
                # The DCM is outside the new stance: no double support can
                # stop it, so the next step lifts off at once.
                early, ds = 0.0, self._cfg.step_adjustment_double_support_s
                st.events = st.events + ((t, f"step {st.step}: DCM outside "
                                          "the stance, double support "
                                          f"cut to {ds:g} s"),)
            self._replan(st, t, x, early, stance=1 - k,
                         double_support_s=ds, from_dcm=adjusted)
        else:
            dcm0 = self._dcm_ref(st, t)[0]
            c = stance_center(st.feet[0], st.feet[1])
            target = np.array([c[0], c[1], 0.5 * (st.feet[0][2]
                                                  + st.feet[1][2])
                               + self.plan.com_height_m])
            T = max(self.plan.final_double_support_s, 0.2)
            st.hold = (t, t + T, dcm0, target)
            st.mode = "final"

    # -- references ---------------------------------------------------------
    def _dcm_ref(self, st: WalkState, t: float):
        """(dcm, dcm_dot, omega, omega_dot) at t."""
        if st.mode == "standing" or (st.traj is None and st.hold is None):
            c = stance_center(st.feet[0], st.feet[1])
            z = 0.5 * (st.feet[0][2] + st.feet[1][2]) \
                + self.plan.com_height_m
            return np.array([c[0], c[1], z]), np.zeros(3), self._omega0, 0.0
        if st.mode in ("final", "safe"):
            t0, t1, a, b = st.hold
            p, v, _ = tasks.min_jerk(t, t0, t1, a, b)
            return np.asarray(p), np.asarray(v), self._omega0, 0.0
        tau = t - st.t0
        frozen = False
        if st.mode == "single":
            s0 = st.sub.steps[0]
            t_end = s0.start_s + s0.duration_s
            if tau > t_end:
                tau, frozen = t_end, True
        r = st.traj.sample(tau)
        v = np.zeros(3) if frozen else r["dcm_dot"]
        if st.mode == "single" and st.ballistic is not None:
            # After a step adjustment: the DCM's own evolution about the
            # stance VRP u0 (eq. 4.6, omega constant) towards the new
            # touchdown, held there if the foot lands late; the vertical
            # from the plan.
            t_a, xi_a, u0, om = st.ballistic
            te = min(t, st.swing.t1)
            h = u0 + (xi_a - u0) * math.exp(om * (te - t_a))
            hd = om * (h - u0) if t <= st.swing.t1 else np.zeros(2)
            return (np.array([h[0], h[1], r["dcm"][2]]),
                    np.array([hd[0], hd[1], v[2]]), r["omega"],
                    0.0 if frozen else r["omega_dot"])
        return r["dcm"], v, r["omega"], 0.0 if frozen else r["omega_dot"]

    def _ecmp_ref(self, st: WalkState, t: float):
        if st.traj is None or st.mode not in ("double", "single"):
            dcm = self._dcm_ref(st, t)[0]
            return np.array([dcm[0], dcm[1], dcm[2]
                             - self.plan.com_height_m])
        tau = t - st.t0
        if st.mode == "single":
            s0 = st.sub.steps[0]
            tau = min(tau, s0.start_s + s0.duration_s)
        e = st.traj.sample(tau)["ecmp"]
        if st.mode == "single" and st.ballistic is not None:
            return np.array([st.ballistic[2][0], st.ballistic[2][1], e[2]])
        return e

    def _vrp_ref(self, st: WalkState, t: float):
        """The plan's VRP at t (the eCMP's time, Fig. 4.8); off the plan
        (standing, final, safe) the VRP of the DCM reference,
        xi_r - xi_dot_r / (omega - omega_dot / omega) (eq. 4.8)."""
        if st.traj is None or st.mode not in ("double", "single"):
            dcm, dcm_dot, om, omd = self._dcm_ref(st, t)
            return dcm - dcm_dot / (om - omd / om)
        tau = t - st.t0
        if st.mode == "single":
            s0 = st.sub.steps[0]
            tau = min(tau, s0.start_s + s0.duration_s)
        r = st.traj.sample(tau)["vrp"]
        if st.mode == "single" and st.ballistic is not None:
            return np.array([st.ballistic[2][0], st.ballistic[2][1], r[2]])
        return r

    def support(self, st: WalkState, t: float) -> np.ndarray:
        w = np.ones(2)
        cfg = self._cfg
        if st.mode == "double":
            s0 = st.sub.steps[0]
            k = cv.FEET.index(s0.foot)
            t_lift = st.t0 + s0.start_s + s0.double_support_s
            if cfg.unload_s > 0 and t > t_lift - cfg.unload_s:
                w[k] = max((t_lift - t) / cfg.unload_s, 0.0)
        elif st.mode == "single" or (st.mode == "safe"
                                     and st.hold_foot is not None):
            k = st.swing_foot if st.mode == "single" else \
                self._safe_swing(st)
            w[k] = 0.0
        if st.land_foot >= 0 and cfg.load_s > 0 and w[st.land_foot] > 0:
            ramp = (t - st.t_land) / cfg.load_s
            if ramp < 1.0:
                w[st.land_foot] = min(w[st.land_foot], max(ramp, 0.05))
        return w

    def _safe_swing(self, st):
        return st.swing_foot if st.swing_foot >= 0 else 0

    def _calc_support(self, context, output):
        st = self._get(context)
        w = self.support(st, context.get_time())
        if st.toe != TOE_NONE and st.mode == "double":
            # A foot on its toe is no kinematic anchor (eq. 3.27 assumes
            # resting contact points): the estimator uses the other foot.
            w[cv.FEET.index(st.sub.steps[0].foot)] = 0.0
        output.SetFromVector(w)

    def _calc_status(self, context, output):
        st = self._get(context)
        output.SetFromVector([MODES.index(st.mode), st.step, st.replans])

    def _calc_refs(self, context, output):
        output.set_value(self._references(self._get(context),
                                          context.get_time()))

    def _references(self, st: WalkState, t: float) -> tasks.TaskReferences:
        dcm, dcm_dot, om, omd = self._dcm_ref(st, t)
        fp = st.feet[:, 0:3].copy()
        fv = np.zeros((2, 3))
        fa = np.zeros((2, 3))
        yaws = st.feet[:, 3].copy()
        fw = np.zeros((2, 3))
        fwd = np.zeros((2, 3))
        heel = hold = None
        R_feet = None
        if st.mode == "single" and st.swing is not None:
            k = st.swing_foot
            p, v, a, y, yd, ydd = st.swing(t)
            fp[k], fv[k], fa[k] = p, v, a
            yaws[k] = y
            fw[k, 2], fwd[k, 2] = yd, ydd
            if st.swing_pitch is not None:
                R_feet = np.array([_rz(y) for y in yaws])
                R_feet[k], fw[k], fwd[k] = self._level(st, t, y, yd, ydd)
        elif st.mode == "double" and st.toe != TOE_NONE:
            k = cv.FEET.index(st.sub.steps[0].foot)
            heel = self._heel_refs[k][st.toe]
            if st.toe != TOE_SHIFTED:
                hold = self._hold_refs[k]
                R_feet = np.array([_rz(y) for y in yaws])
                R_feet[k], fw[k], fwd[k] = self._pivot(st, t, yaws[k])
        elif st.mode == "safe" and st.hold_foot is not None:
            k = self._safe_swing(st)
            fp[k] = st.hold_foot[0]
            yaws[k] = st.hold_foot[1]
        dyaw = math.atan2(math.sin(yaws[1] - yaws[0]),
                          math.cos(yaws[1] - yaws[0]))
        pelvis_yaw = yaws[0] + 0.5 * dyaw
        n = cv.NUM_CONTROLLED
        z3 = np.zeros(3)
        return tasks.TaskReferences(
            support=self.support(st, t), dcm=dcm, dcm_dot=dcm_dot,
            omega=om, omega_dot=omd, foot_p=fp, foot_v=fv, foot_a=fa,
            foot_R=(np.array([_rz(y) for y in yaws]) if R_feet is None
                    else R_feet), foot_w=fw,
            foot_wd=fwd, pelvis_R=_rz(pelvis_yaw) @ self._pelvis_R0,
            pelvis_w=z3, pelvis_wd=z3, q=self._q, qd=np.zeros(n),
            qdd=np.zeros(n), heel_contacts=heel, foot_hold=hold)

    def _pivot_pitch(self, st, t):
        cfg = self._cfg
        t0 = st.toe_t + cfg.toe_off_shift_s
        return tuple(float(v) for v in tasks.min_jerk(
            t, t0, t0 + cfg.toe_off_pivot_s, 0.0,
            cfg.toe_off_max_pitch_rad))

    def _pivot(self, st, t, yaw):
        """Pivoting sole (R, w, wd): the pitch from level at heel-off to
        ``toe_off_max_pitch_rad`` (minimum jerk over ``toe_off_pivot_s``),
        then held there."""
        th, thd, thdd = self._pivot_pitch(st, t)
        Rz = _rz(yaw)
        return Rz @ _ry(th), thd * Rz[:, 1], thdd * Rz[:, 1]

    def _level(self, st, t, y, yd, ydd):
        """Swing sole (R, w, wd) after a toe-off, about the yawing foot's
        y axis: the pitch goes on from the pivot's reference at lift-off
        (pitch and rate ``st.swing_pitch``) to ``toe_off_max_pitch_rad``
        by ``toe_off_swing_peak_fraction`` of the swing, then back to
        level by ``toe_off_level_fraction`` (quintics, zero end
        accelerations)."""
        cfg, sw = self._cfg, st.swing
        T = sw.t1 - sw.t0
        ta = sw.t0 + cfg.toe_off_swing_peak_fraction * T
        tb = sw.t0 + cfg.toe_off_level_fraction * T
        top = cfg.toe_off_max_pitch_rad
        if t < ta:
            th, thd, thdd = _quintic(t, sw.t0, ta, st.swing_pitch[0],
                                     st.swing_pitch[1], top, 0.0)
        else:
            th, thd, thdd = _quintic(t, ta, tb, top, 0.0, 0.0, 0.0)
        Rz = _rz(y)
        ey = Rz[:, 1]
        ez = np.array([0.0, 0.0, 1.0])
        w = yd * ez + thd * ey
        wd = ydd * ez + thdd * ey + thd * yd * np.cross(ez, ey)
        return Rz @ _ry(th), w, wd
