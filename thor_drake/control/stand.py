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
station is :func:`thor_drake.control.controller.add_whole_body_controller`;
the Chapter 3 metrics of a run are in ``thor_drake.metrics``.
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
