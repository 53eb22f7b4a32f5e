"""Seeded random footstep plans inside the walking envelope.

The envelope of flat-ground plans the step behaviour is built and tested
for (:data:`ENVELOPE`; docs/walking.md states it):

======================== ================ =================================
quantity                 range            note
======================== ================ =================================
stride (x, heading frame) -0.05 .. 0.20 m  between consecutive footholds
                                          (walk_cement: 0.175 m)
stance width             0.17 .. 0.25 m   between the feet's centre lines
yaw per step             -0.15 .. 0.15 rad  the heading turns by this
step duration            2.8 .. 3.6 s     (walk_cement: 3.5 s)
double support           0.30 .. 0.40     of the step duration
                                          (walk_cement: 0.375)
swing apex               0.06 .. 0.10 m
step height              0 m              flat ground
======================== ================ =================================

Each plan starts from THOR's nominal stance (feet 0.19 m apart), alternates
feet starting with a random one, and ends with the feet side by side.  A
generated plan is validated like any plan file (no overlap, reach).
"""

import math

import numpy as np

from thor_drake.planning.footsteps import FootstepPlan

#: The walking envelope (min, max) per quantity (module docstring).
ENVELOPE = {
    "stride_m": (-0.05, 0.20),
    "width_m": (0.17, 0.25),
    "yaw_per_step_rad": (-0.15, 0.15),
    "duration_s": (2.8, 3.6),
    "double_support_fraction": (0.30, 0.40),
    "swing_apex_m": (0.06, 0.10),
}
#: THOR's nominal stance: the soles' frames 0.19 m apart.
NOMINAL_WIDTH_M = 0.19
#: Largest number of steps of a random plan.
MAX_RANDOM_STEPS = 50


def random_plan(seed: int, steps: int, *, com_height_m: float = 0.80
                ) -> dict:
    """A plan mapping (the plan-file schema) drawn from :data:`ENVELOPE`."""
    from thor_drake.errors import ThorInputError

    if not 1 <= steps <= MAX_RANDOM_STEPS:
        raise ThorInputError(f"--steps must be in [1, {MAX_RANDOM_STEPS}], "
                             f"got {steps}")
    if not 0 <= seed < 2 ** 32:
        raise ThorInputError(f"--seed must be in [0, 2^32), got {seed}")
    rng = np.random.default_rng(seed)

    def u(key):
        lo, hi = ENVELOPE[key]
        return float(rng.uniform(lo, hi))

    half = 0.5 * NOMINAL_WIDTH_M
    feet = {"left": [0.0, half, 0.0, 0.0], "right": [0.0, -half, 0.0, 0.0]}
    # The heading frame: its origin between the feet, x along the heading.
    origin = np.zeros(2)
    heading = 0.0
    foot = "left" if rng.uniform() < 0.5 else "right"
    out = []
    for i in range(steps):
        last = i == steps - 1
        if last:
            # Close the stance: beside the other foot, same heading.
            other = feet["right" if foot == "left" else "left"]
            heading = other[3]
            side = 1.0 if foot == "left" else -1.0
            c, s = math.cos(heading), math.sin(heading)
            width = u("width_m")
            x = other[0] - s * side * width
            y = other[1] + c * side * width
        else:
            heading += u("yaw_per_step_rad")
            side = 1.0 if foot == "left" else -1.0
            origin = origin + u("stride_m") * np.array(
                [math.cos(heading), math.sin(heading)])
            c, s = math.cos(heading), math.sin(heading)
            width = u("width_m")
            x = origin[0] - s * side * 0.5 * width
            y = origin[1] + c * side * 0.5 * width
        pose = [round(float(x), 4), round(float(y), 4), 0.0,
                round(float(heading), 4)]
        dur = round(u("duration_s"), 3)
        ds = round(dur * u("double_support_fraction"), 3)
        out.append({"foot": foot, "pose": pose, "duration_s": dur,
                    "double_support_s": ds,
                    "swing_apex_m": round(u("swing_apex_m"), 3)})
        feet[foot] = pose
        foot = "right" if foot == "left" else "left"
    plan = {
        "initial": {"left_foot": [0.0, half, 0.0, 0.0],
                    "right_foot": [0.0, -half, 0.0, 0.0]},
        "com_height_m": com_height_m,
        "single_support_com_height_m": com_height_m,
        "dt_s": 0.005,
        "final_double_support_s": 1.5,
        "steps": out,
    }
    FootstepPlan.from_dict(plan, source=f"random plan (seed {seed})")
    return plan


def plan_yaml(plan: dict, *, header: str = "") -> str:
    """The plan as YAML text in the style of diagrams/plans/ (one step per
    line)."""
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    i = plan["initial"]
    lines += ["initial:",
              f"  left_foot: {i['left_foot']}",
              f"  right_foot: {i['right_foot']}",
              f"com_height_m: {plan['com_height_m']}",
              f"single_support_com_height_m: "
              f"{plan['single_support_com_height_m']}",
              f"dt_s: {plan['dt_s']}",
              f"final_double_support_s: {plan['final_double_support_s']}",
              "steps:"]
    for s in plan["steps"]:
        lines.append(
            f"  - {{foot: {s['foot']}, pose: {s['pose']}, duration_s: "
            f"{s['duration_s']}, double_support_s: {s['double_support_s']},"
            f" swing_apex_m: {s['swing_apex_m']}}}")
    return "\n".join(lines) + "\n"
