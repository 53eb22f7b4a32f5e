"""Footstep plans: foothold poses and step timing, loaded from YAML.

A :class:`FootstepPlan` is what a high-level footstep planner hands the DCM
planner (dissertation Sec. 4.5): the initial stance, a list of steps
(swing foot, foothold pose, step and double-support durations, swing apex)
and the CoM height targets.  Pure Python + numpy; no Drake import.

Plan file schema (YAML; the keys marked optional may be omitted)::

    initial:
      left_foot: [x, y, z, yaw]      # metres, radians (sole frame, below
      right_foot: [x, y, z, yaw]     #   the ankle, on the ground)
      com: [x, y, z]                 # optional; default above the stance
                                     #   centre at com_height_m
      com_velocity: [vx, vy, vz]     # optional; default zero
    com_height_m: 0.80               # initial CoM height above the feet
    single_support_com_height_m: 0.85
    dt_s: 0.005                      # optional; default 0.005
    final_double_support_s: 1.0      # optional; default: the last step's
                                     #   double_support_s
    steps:
      - {foot: left, pose: [x, y, z, yaw], duration_s: 1.0,
         double_support_s: 0.33, swing_apex_m: 0.09}

Each step is one double-support phase (``double_support_s``: the weight
moves onto the stance foot, the foot *not* named by ``foot``) followed by a
single-support phase (``duration_s - double_support_s``) in which ``foot``
swings to ``pose``.  After the last step a final double support of
``final_double_support_s`` ends the plan.  A step may carry an optional
``start_s`` (absolute start time): it must be strictly greater than the
previous step's and not before the previous step ends; a gap lengthens the
step's double support.  ``swing_apex_m`` is optional (default 0.10 m).

Validation (every failure is a :class:`~thor_drake.errors.ThorInputError`
naming the file and the offending item): missing file, malformed YAML,
unknown or missing keys, wrong shapes, NaN/inf, non-increasing times, zero
or negative durations, a step longer than the leg allows
(:data:`MAX_STEP_LENGTH_M` horizontally, :data:`MAX_STEP_HEIGHT_M`
vertically, measured between the ankles of the new foothold and the stance
foot), and overlapping soles (the sole rectangles below, in plan view).

Sole geometry (THOR foot, ankle-centred sole frame, x toe-ward): heel at
:data:`SOLE_HEEL_X_M` = -0.09 m, toe at :data:`SOLE_TOE_X_M` = +0.16 m,
+-:data:`SOLE_HALF_WIDTH_M` = 0.07 m laterally (0.25 m x 0.14 m).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from thor_drake.errors import ThorInputError
from thor_drake.schema import short

#: Sole rectangle in the foot frame (metres, x toe-ward, y left).
SOLE_HEEL_X_M = -0.09
SOLE_TOE_X_M = 0.16
SOLE_HALF_WIDTH_M = 0.07
#: Sole centre ahead of the ankle (metres): (heel + toe) / 2.
SOLE_CENTER_X_M = 0.5 * (SOLE_HEEL_X_M + SOLE_TOE_X_M)
#: Leg reach limits between the new foothold and the stance foot (ankle to
#: ankle).  0.6 m horizontal is a little more than THOR's 0.35 m stride with
#: toe-off (Fig. 4.9) plus the 0.2-0.3 m hip width; 0.3 m vertical bounds the
#: 0.28 m step of Fig. 4.5.
MAX_STEP_LENGTH_M = 0.6
MAX_STEP_HEIGHT_M = 0.3
DEFAULT_DT_S = 0.005
#: Plan limits, checked before any planning: the planner's memory and time
#: grow with the grid samples (duration / dt_s) and its MPC matrices with
#: (mpc_window / dt_s)^2.  600 s is a walk of several minutes (about 700
#: steps at 0.8 s; measured: 200 000 samples at 3 ms plan in 0.3 s, 0.2
#: GB).  0.5 ms is 10x finer than the 5 ms default: its 0.5 s MPC window
#: then has 1000 samples (0.12 GB, 0.7 s per plan), whereas 0.1 ms took
#: 1.5 GB and 2.7 s per plan for a 4 s walk.
MAX_PLAN_DURATION_S = 600.0
MIN_DT_S = 5e-4
MAX_PLAN_SAMPLES = 200_000
#: Most steps in a plan (each at least 0.3 s with its double support).
MAX_PLAN_STEPS = 2000
DEFAULT_SWING_APEX_M = 0.10

_TOP_KEYS = {"initial", "com_height_m", "single_support_com_height_m",
             "dt_s", "final_double_support_s", "steps"}
_INITIAL_KEYS = {"left_foot", "right_foot", "com", "com_velocity"}
_STEP_KEYS = {"foot", "pose", "duration_s", "double_support_s",
              "swing_apex_m", "start_s"}


@dataclass(frozen=True)
class Footstep:
    """One step: ``foot`` swings to ``pose`` after a double support.

    Args:
        foot: "left" or "right", the swing foot.
        pose: [x, y, z, yaw] of the new foothold (m, rad).
        duration_s: double support + single support (s).
        double_support_s: the double support that starts the step (s).
        swing_apex_m: swing foot clearance above the higher foothold (m).
        start_s: absolute start time of the step (s).
    """
    foot: str
    pose: np.ndarray
    duration_s: float
    double_support_s: float
    swing_apex_m: float = DEFAULT_SWING_APEX_M
    start_s: float = 0.0


@dataclass(frozen=True)
class Phase:
    """A contact phase of the schedule.

    Args:
        kind: "double" or "single".
        t_start, t_end: phase interval (s).
        step_index: the step this phase belongs to (``len(steps)`` for the
            final double support).
        left, right: foot poses [x, y, z, yaw] during the phase (in single
            support, the swing foot's pose at lift-off).
        support: "both", "left" or "right".
        next_support: the foot that carries the robot at the end of a double
            support (the stance foot of the coming single support), or
            "both" for the final double support.
    """
    kind: str
    t_start: float
    t_end: float
    step_index: int
    left: np.ndarray
    right: np.ndarray
    support: str
    next_support: str

    def foot_pose(self, foot: str) -> np.ndarray:
        return self.left if foot == "left" else self.right


@dataclass(frozen=True)
class FootstepPlan:
    """A validated footstep plan (see the module docstring for the schema).

    Construct with :meth:`load` (YAML file) or :meth:`from_dict`; both
    validate.  Times start at 0 at the beginning of the first step.
    """
    initial_left_foot: np.ndarray
    initial_right_foot: np.ndarray
    com_height_m: float
    single_support_com_height_m: float
    steps: tuple
    dt_s: float = DEFAULT_DT_S
    final_double_support_s: float = 0.0
    initial_com: np.ndarray | None = None
    initial_com_velocity: np.ndarray = field(
        default_factory=lambda: np.zeros(3))
    source: str = "<plan>"

    # -- loading --------------------------------------------------------
    @classmethod
    def load(cls, path) -> "FootstepPlan":
        """Loads and validates a plan file.

        Raises:
            ThorInputError: the file is missing or malformed, or the plan is
                invalid; the message names the file and the item.
        """
        from thor_drake.schema import parse_yaml, read_text

        path = Path(path)
        if not path.is_file():
            raise ThorInputError(f"plan file {path} does not exist")
        try:
            text = read_text(path)
        except ThorInputError as e:
            if "codec" in str(e):
                raise ThorInputError(f"{path}: not a text file") from None
            raise
        data = parse_yaml(text, str(path), tags=False)
        return cls.from_dict(data, source=str(path))

    @classmethod
    def from_dict(cls, data, *, source: str = "<plan>") -> "FootstepPlan":
        """Validates a parsed plan mapping (same schema as the file)."""
        def fail(msg):
            raise ThorInputError(f"{source}: {msg}")

        if not isinstance(data, dict):
            fail("the plan must be a mapping with keys "
                 f"{sorted(_TOP_KEYS)}, got {type(data).__name__}")
        _check_keys(data, _TOP_KEYS, "plan", fail,
                    required=("initial", "com_height_m",
                              "single_support_com_height_m", "steps"))
        initial = data["initial"]
        if not isinstance(initial, dict):
            fail("initial must be a mapping")
        _check_keys(initial, _INITIAL_KEYS, "initial", fail,
                    required=("left_foot", "right_foot"))
        left = _vector(initial["left_foot"], 4, "initial.left_foot", fail)
        right = _vector(initial["right_foot"], 4, "initial.right_foot", fail)
        com = (None if initial.get("com") is None else
               _vector(initial["com"], 3, "initial.com", fail))
        com_v = (np.zeros(3) if initial.get("com_velocity") is None else
                 _vector(initial["com_velocity"], 3, "initial.com_velocity",
                         fail))
        h0 = _positive(data["com_height_m"], "com_height_m", fail)
        h1 = _positive(data["single_support_com_height_m"],
                       "single_support_com_height_m", fail)
        dt = _positive(data.get("dt_s", DEFAULT_DT_S), "dt_s", fail)
        if dt < MIN_DT_S:
            fail(f"dt_s must be >= {MIN_DT_S:g} s, got {dt:g}")
        steps_in = data["steps"]
        if not isinstance(steps_in, list) or not steps_in:
            fail("steps must be a non-empty list of steps")
        if len(steps_in) > MAX_PLAN_STEPS:
            fail(f"steps: at most {MAX_PLAN_STEPS} steps, got "
                 f"{len(steps_in)}")
        steps = []
        prev_start = None
        prev_end = 0.0
        for i, s in enumerate(steps_in):
            name = f"steps[{i}]"
            if not isinstance(s, dict):
                fail(f"{name} must be a mapping")
            _check_keys(s, _STEP_KEYS, name, fail,
                        required=("foot", "pose", "duration_s",
                                  "double_support_s"))
            foot = s["foot"]
            if foot not in ("left", "right"):
                fail(f"{name}.foot must be 'left' or 'right', got "
                 f"{short(foot)}")
            pose = _vector(s["pose"], 4, f"{name}.pose", fail)
            dur = _positive(s["duration_s"], f"{name}.duration_s", fail)
            ds = _positive(s["double_support_s"],
                           f"{name}.double_support_s", fail)
            if ds >= dur:
                fail(f"{name}: double_support_s ({ds:g} s) must be shorter "
                     f"than duration_s ({dur:g} s) so that single support "
                     "has a positive duration")
            apex = _number(s.get("swing_apex_m", DEFAULT_SWING_APEX_M),
                           f"{name}.swing_apex_m", fail)
            if apex < 0:
                fail(f"{name}.swing_apex_m must be >= 0, got {apex:g}")
            if "start_s" in s:
                start = _number(s["start_s"], f"{name}.start_s", fail)
                if start < 0:
                    fail(f"{name}.start_s must be >= 0, got {start:g}")
                if prev_start is not None and start <= prev_start:
                    fail(f"non-increasing times: {name}.start_s = {start:g}"
                         f" s is not after steps[{i - 1}] start "
                         f"{prev_start:g} s")
                if start < prev_end - 1e-12:
                    fail(f"{name}.start_s = {start:g} s is before "
                         f"steps[{i - 1}] ends at {prev_end:g} s")
            else:
                start = prev_end
            if start + dur > MAX_PLAN_DURATION_S:
                fail(f"{name} ends at {start + dur:g} s; a plan may last at "
                     f"most {MAX_PLAN_DURATION_S:g} s")
            steps.append(Footstep(foot=foot, pose=pose, duration_s=dur,
                                  double_support_s=ds, swing_apex_m=apex,
                                  start_s=start))
            prev_start = start
            prev_end = start + dur
        final_ds = _positive(
            data.get("final_double_support_s", steps[-1].double_support_s),
            "final_double_support_s", fail)
        total = prev_end + final_ds
        if total > MAX_PLAN_DURATION_S:
            fail(f"the plan lasts {total:g} s (final_double_support_s "
                 f"included); at most {MAX_PLAN_DURATION_S:g} s")
        if total / dt > MAX_PLAN_SAMPLES:
            fail(f"dt_s = {dt:g} s over the plan's {total:g} s gives "
                 f"{total / dt:.0f} samples; at most {MAX_PLAN_SAMPLES} "
                 "(raise dt_s)")
        shortest = min(min(s.double_support_s,
                           s.duration_s - s.double_support_s) for s in steps)
        shortest = min(shortest, final_ds)
        if dt > shortest:
            fail(f"dt_s = {dt:g} s is longer than the shortest phase "
                 f"({shortest:g} s)")
        plan = cls(initial_left_foot=left, initial_right_foot=right,
                   com_height_m=h0, single_support_com_height_m=h1,
                   steps=tuple(steps), dt_s=dt,
                   final_double_support_s=final_ds, initial_com=com,
                   initial_com_velocity=com_v, source=source)
        plan._check_geometry(fail)
        return plan

    # -- geometry checks --------------------------------------------------
    def _check_geometry(self, fail) -> None:
        feet = {"left": self.initial_left_foot,
                "right": self.initial_right_foot}
        if soles_overlap(feet["left"], feet["right"]):
            fail("initial feet overlap (sole rectangles intersect)")
        for i, s in enumerate(self.steps):
            stance = "right" if s.foot == "left" else "left"
            d = s.pose[:3] - feet[stance][:3]
            horiz = float(np.hypot(d[0], d[1]))
            if horiz > MAX_STEP_LENGTH_M:
                fail(f"steps[{i}] is too long: its foothold is {horiz:.3f} m"
                     f" horizontally from the {stance} (stance) foot; the "
                     f"leg allows {MAX_STEP_LENGTH_M} m")
            if abs(d[2]) > MAX_STEP_HEIGHT_M:
                fail(f"steps[{i}] is too high: its foothold is "
                     f"{d[2]:+.3f} m vertically from the {stance} (stance) "
                     f"foot; the leg allows +-{MAX_STEP_HEIGHT_M} m")
            if soles_overlap(s.pose, feet[stance]):
                fail(f"steps[{i}]: the {s.foot} foot overlaps the {stance} "
                     "(stance) foot (sole rectangles intersect)")
            feet[s.foot] = s.pose

    # -- schedule ---------------------------------------------------------
    @property
    def duration_s(self) -> float:
        """Total plan duration (s), final double support included."""
        last = self.steps[-1]
        return last.start_s + last.duration_s + self.final_double_support_s

    def phases(self) -> list[Phase]:
        """The contact schedule: for each step a double then a single
        support phase, then the final double support."""
        left = self.initial_left_foot.copy()
        right = self.initial_right_foot.copy()
        out = []
        t = 0.0
        for i, s in enumerate(self.steps):
            stance = "right" if s.foot == "left" else "left"
            t_ds_end = s.start_s + s.double_support_s
            t_end = s.start_s + s.duration_s
            out.append(Phase("double", t, t_ds_end, i, left.copy(),
                             right.copy(), "both", stance))
            out.append(Phase("single", t_ds_end, t_end, i, left.copy(),
                             right.copy(), stance, stance))
            if s.foot == "left":
                left = s.pose.copy()
            else:
                right = s.pose.copy()
            t = t_end
        out.append(Phase("double", t, t + self.final_double_support_s,
                         len(self.steps), left.copy(), right.copy(), "both",
                         "both"))
        return out

    def double_support_onsets(self) -> np.ndarray:
        """Start times of every double support (s), the final one included.
        The DcmPlanner replans at these times."""
        return np.array([p.t_start for p in self.phases()
                         if p.kind == "double"])

    def final_feet(self) -> tuple[np.ndarray, np.ndarray]:
        p = self.phases()[-1]
        return p.left, p.right

    def initial_com_position(self) -> np.ndarray:
        """The given initial CoM, or com_height_m above the stance centre."""
        if self.initial_com is not None:
            return self.initial_com.copy()
        c = stance_center(self.initial_left_foot, self.initial_right_foot)
        return np.array([c[0], c[1], c[2] + self.com_height_m])

    def with_dt(self, dt_s: float) -> "FootstepPlan":
        """The same plan sampled at another period."""
        return dataclasses.replace(self, dt_s=float(dt_s))


# -- foot geometry ----------------------------------------------------------
def foot_point(pose, x_offset: float, y_offset: float = 0.0) -> np.ndarray:
    """A point given in the foot frame (offsets along the foot's x and y
    axes, metres), in world coordinates; z is the foothold height."""
    pose = np.asarray(pose, dtype=float)
    c, s = math.cos(pose[3]), math.sin(pose[3])
    return np.array([pose[0] + c * x_offset - s * y_offset,
                     pose[1] + s * x_offset + c * y_offset, pose[2]])


def sole_center(pose) -> np.ndarray:
    """Centre of the sole rectangle (world)."""
    return foot_point(pose, SOLE_CENTER_X_M)


def stance_center(left_pose, right_pose) -> np.ndarray:
    """Midpoint of the two sole centres (world)."""
    return 0.5 * (sole_center(left_pose) + sole_center(right_pose))


def sole_corners(pose) -> np.ndarray:
    """The 4 sole corners in plan view (4 x 2, counter-clockwise)."""
    xs = (SOLE_HEEL_X_M, SOLE_TOE_X_M, SOLE_TOE_X_M, SOLE_HEEL_X_M)
    ys = (-SOLE_HALF_WIDTH_M, -SOLE_HALF_WIDTH_M, SOLE_HALF_WIDTH_M,
          SOLE_HALF_WIDTH_M)
    return np.array([foot_point(pose, x, y)[:2] for x, y in zip(xs, ys)])


def soles_overlap(pose_a, pose_b) -> bool:
    """True if the two sole rectangles intersect in plan view (separating
    axis test; touching edges do not count as overlap)."""
    a, b = sole_corners(pose_a), sole_corners(pose_b)
    for poly in (a, b):
        for k in range(4):
            edge = poly[(k + 1) % 4] - poly[k]
            axis = np.array([-edge[1], edge[0]])
            pa, pb = a @ axis, b @ axis
            if pa.max() <= pb.min() + 1e-12 or pb.max() <= pa.min() + 1e-12:
                return False
    return True


# -- parsing helpers ----------------------------------------------------------
def _check_keys(d, allowed, where, fail, required=()):
    unknown = sorted(str(k) for k in d if k not in allowed)
    if unknown:
        fail(f"unknown key(s) {short(unknown)} in {where}; allowed: "
             f"{sorted(allowed)}")
    for k in required:
        if k not in d:
            fail(f"missing key {k!r} in {where}")


def _number(v, name, fail) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        fail(f"{name} must be a number, got {short(v)}")
    v = float(v)
    if not math.isfinite(v):
        fail(f"{name} must be finite, got {short(v)}")
    return v


def _positive(v, name, fail) -> float:
    v = _number(v, name, fail)
    if v <= 0:
        fail(f"{name} must be > 0, got {v:g}")
    return v


def _vector(v, n, name, fail) -> np.ndarray:
    if not isinstance(v, (list, tuple)) or len(v) != n:
        fail(f"{name} must be a list of {n} numbers, got {short(v)}")
    return np.array([_number(x, f"{name}[{k}]", fail)
                     for k, x in enumerate(v)])
