"""Whole-body QP controller (dissertation Sec. 3.4, eqs. 3.11-3.18).

Decision variables x = [qdd (36); rho (32)]: the controller model's
generalized accelerations (floating base [w; v] in world, then the 30 joints
in the plant's v order) and 4 friction-pyramid coefficients per contact
point for the 8 sole corners (4 per foot, all always present; inactive ones
are bounded to zero).

    min  sum_t || C_t (b_t - Jdot_t v - J_t qdd) ||^2
         + lambda_qdd ||qdd||^2 + lambda_rho ||rho||^2          # (eq. 3.12)
    s.t. A qdd + Adot v = sum_c W_c beta_c rho_c + w_g           # (eq. 3.13)
         q_lo <= q + T v + T^2/2 qdd <= q_hi   (joints, T=0.15 s) # (eq. 3.14)
         tau_lo <= tau(qdd, rho) <= tau_hi                        # (eq. 3.15)
         |J_l^-T tau| <= f_max for the 4 parallel hip/ankle pairs
         0 <= rho (<= 0 for inactive contacts)                    # (eq. 3.16)

with tau from the lower 30 rows of eq. 3.18,
tau = [M qdd + C - sum_c J_c^T beta_c rho_c]_actuated (no torque
variables).  The program is built once as a Drake MathematicalProgram
and its coefficients are updated in place every tick (UpdateCoefficients /
set_bounds); the solver is a config choice (OSQP, Clarabel, or the dense
proxsuite solver fed from the program's own matrices, or quadprog fed
from the same coefficients through a cached layout of the program's
constraints; see :class:`WbcProblem`).

Centroidal momentum (Drake order h = [k; l] about the CoM, world axes):
A = X M[0:6, :] with X = [[I, -[r]x], [0, I]], r = p_com - p_pelvis
(equal to Drake's CalcSpatialMomentumInWorldAboutPoint), and
Adot v = X (C(q, v) v)[0:6]: the rate of the
centroidal momentum at qdd = 0 is the total external wrench needed, i.e. the
top six rows of the equations of motion shifted to the CoM.  So eq. 3.13 is
exactly the floating-base rows of eq. 3.1 and the eq. 3.18 torques are the
plant's inverse dynamics (tests/test_wbc.py checks both).

Friction pyramid (eq. 3.11): beta_c columns (n + mu t_i) / sqrt(1 + mu^2)
with n = world z (flat support surface) and t_i = +-x, +-y: inscribed in
the Coulomb cone.

Contact points: the four corners of each sole's bottom face (x in
{-0.09, 0.16}, y in {-0.07, 0.07} in the sole body frame, z = -0.035: the
``*_sole_frame`` plane, where the corner spheres touch the ground), moved
``contact_inset_m`` (1 cm) inwards: the virtual toe and heel contacts of
Sec. 3.7, so the optimized CoP cannot reach the edge about which the foot
would tip.  The optimized wrench acts in the sole plane, where the real
contact forces act.

Safe fallback (documented, counted): if the estimated state is not finite,
the solver fails, its output is not finite, or the solution is
inadmissible (its linear momentum rate misses the objective by more than
``max_momentum_error_ratio`` m g: e.g. torque limits below the gravity
load, where the QP is still feasible but its answer is to fall), the
controller outputs the last good torques decaying to zero with time constant
``fallback_decay_s``, while the station's low-level joint damping stays on
("decaying to damping"); the QP coefficients are never updated with NaN.
A NaN torque is never output.
"""

import dataclasses as dc
import math
import time
from dataclasses import dataclass

import numpy as np

from thor_drake import conventions as cv
from thor_drake.control import tasks
from thor_drake.errors import ThorInputError

GRAVITY = 9.81
SOLVERS = ("osqp", "clarabel", "proxsuite", "quadprog")
NUM_CONTACTS = 8
BASIS = 4
# Sole geometry (re-exported here for the QP's users).
from thor_drake.model import (HEEL_CORNERS,  # noqa: E402,F401
                              SOLE_CENTER_XY, SOLE_CORNERS, SOLE_DEPTH,
                              SOLE_FRAME_OFFSET, TOE_CORNERS,
                              contact_corners)

# Status codes of the ``solve_status`` output.
STATUS_OK = 0
STATUS_SOLVER_FAILED = 1
STATUS_BAD_STATE = 2
STATUS_BAD_OUTPUT = 3
STATUS_INADMISSIBLE = 4


@dc.dataclass
class WbcWeights:
    """Task weights (diagonal of Q_b = C_b^T C_b, eq. 3.12).

    Defaults: Table 3.1.  ``head`` is not in Table 3.1 (THOR's head is not
    a whole-body task): it takes the arm weight.  The regularisation
    weights are not in the dissertation; they only have to make the QP
    strictly convex (Sec. 3.4.3) without biasing the tasks:

    * ``qdd_regularization`` 1e-4 (rad/s^2)^-2: the leg joints have no
      task of their own; 1e-4 against the 1e4 contact weight and the 10 N^-2
      momentum weight (with A entries ~ 60 kg m) keeps the bias on any task
      below 1e-6 of its weight.
    * ``rho_regularization`` 1e-4 N^-2: spreads the contact forces over the
      corners (the internal force distribution is otherwise free).  At a
      static state it lowers the net normal force by at most a relative
      lambda_rho (1 + mu^2) / w_l, i.e. 1.4e-5 (tests/test_wbc.py derives
      and checks the bound).

    Attributes:
        linear_momentum: weight of the linear momentum rate task (l_dot,
            N), Table 3.1.
        angular_momentum: weight of the angular momentum rate task (k_dot,
            N m), Table 3.1.
        arms: weight of the arm joint tasks, Table 3.1.
        waist: weight of the waist joint tasks, Table 3.1.
        head: weight of the neck joint tasks (the arm weight; not in
            Table 3.1).
        contact_points: weight of the contact-point acceleration tasks
            (zero acceleration of the loaded sole corners), Table 3.1.
        swing_foot_linear: weight of the swing sole position task,
            Table 3.1.
        swing_foot_angular: weight of the swing sole orientation task,
            Table 3.1.
        pelvis_angular: weight of the pelvis orientation task, Table 3.1.
        qdd_regularization: lambda_qdd of eq. 3.12 [(rad/s^2)^-2] (see
            above).
        rho_regularization: lambda_rho of eq. 3.12 [N^-2] (see above).
        cop_regularization: weight [(N m)^-2] of each loaded sole's
            moment about its centre (the x and y moments of its corner
            forces, i.e. its CoP offset times its load).  Not in the
            dissertation (the CoP objective of IHMC's momentum-based
            controller is the same idea).  The terrain walks use 0.03, 3%
            of the k_dot weight: in single support, where the sole's
            moment is what the k_dot task asks for, it gives way by about
            3%; in double support, where the two feet's load split can
            make the same net CoP, it
            decides the split, so that each sole stays near flat on
            compliant ground (docs/wbc.md).  0 (the default) gives the
            eq. 3.12 cost.
    """
    linear_momentum: float = 10.0      # Table 3.1 (l_dot, N)
    angular_momentum: float = 1.0      # Table 3.1 (k_dot, N m)
    arms: float = 6.0                  # Table 3.1
    waist: float = 100.0               # Table 3.1
    head: float = 6.0
    contact_points: float = 10000.0    # Table 3.1
    swing_foot_linear: float = 1000.0  # Table 3.1
    swing_foot_angular: float = 1000.0  # Table 3.1
    pelvis_angular: float = 30.0       # Table 3.1
    qdd_regularization: float = 1e-4
    rho_regularization: float = 1e-4
    cop_regularization: float = 0.0


@dc.dataclass
class WbcGains:
    """Task-controller gains (eqs. 3.21, 3.22).  Defaults: Table 3.1, and the
    integral gains quoted in Sec. 3.7 (swing foot linear and angular
    diag(100, 100, 100), pelvis angular diag(50, 50, 30)).  The head takes
    the arm gains (not in Table 3.1).  Contact points: K = B = 0
    (Table 3.1), i.e. desired acceleration zero.

    Joint-space gains are per joint, [1/s^2] for kp and [1/s] for kd;
    Cartesian ones are per world axis [x, y, z] (ki: [1/s^3]).

    Attributes:
        arms_kp, arms_kd: arm joint PD gains (eq. 3.22), Table 3.1.
        waist_kp, waist_kd: waist joint PD gains, Table 3.1.
        head_kp, head_kd: neck joint PD gains (the arm gains).
        swing_foot_kp_linear, swing_foot_kd_linear, swing_foot_ki_linear:
            swing sole position PID gains (eq. 3.21), Table 3.1 and
            Sec. 3.7.
        swing_foot_kp_angular, swing_foot_kd_angular, swing_foot_ki_angular:
            swing sole orientation PID gains, Table 3.1 and Sec. 3.7.
        pelvis_kp_angular, pelvis_kd_angular, pelvis_ki_angular: pelvis
            orientation PID gains, Table 3.1 and Sec. 3.7.
        integral_limit: anti-windup clamp of every integral state of the
            error over time (m s for positions, rad s for orientations).
    """
    arms_kp: float = 15.0
    arms_kd: float = 10.0
    waist_kp: float = 40.0
    waist_kd: float = 20.0
    head_kp: float = 15.0
    head_kd: float = 10.0
    swing_foot_kp_linear: list[float] = dc.field(
        default_factory=lambda: [150.0, 150.0, 200.0])
    swing_foot_kd_linear: list[float] = dc.field(
        default_factory=lambda: [20.0, 20.0, 20.0])
    swing_foot_ki_linear: list[float] = dc.field(
        default_factory=lambda: [100.0, 100.0, 100.0])
    swing_foot_kp_angular: list[float] = dc.field(
        default_factory=lambda: [100.0, 100.0, 100.0])
    swing_foot_kd_angular: list[float] = dc.field(
        default_factory=lambda: [10.0, 10.0, 20.0])
    swing_foot_ki_angular: list[float] = dc.field(
        default_factory=lambda: [100.0, 100.0, 100.0])
    pelvis_kp_angular: list[float] = dc.field(
        default_factory=lambda: [70.0, 70.0, 30.0])
    pelvis_kd_angular: list[float] = dc.field(
        default_factory=lambda: [30.0, 30.0, 15.0])
    pelvis_ki_angular: list[float] = dc.field(
        default_factory=lambda: [50.0, 50.0, 30.0])
    #: Anti-windup: every integral state is clamped to this (m or rad s).
    integral_limit: float = 0.05


@dc.dataclass
class LowLevelGains:
    """What the controller sends to the station besides the feedforward
    torque: the joint damping B about the velocity setpoint
    (v_est + qdd T_wbc / 2) and stiffness K about the estimated position.
    With ideal explicit 500 Hz actuation, B T / I must stay well below 2
    (JointGains docstring): the ankle drives the foot (I ~ 0.005 kg m^2,
    B <= 1 gives 0.4), the wrist and head ~ 0.002 kg m^2.  Stiffness is
    zero: the QP torque does the work (Sec. 3.6.1: "low-gain velocity
    feedback").

    Attributes:
        leg_damping: B of hip yaw, roll, pitch and knee (N m s/rad).
        ankle_damping: B of the ankle pitch and roll (N m s/rad).
        waist_damping: B of the waist joints (N m s/rad).
        arm_damping: B of the shoulder and elbow joints (N m s/rad).
        wrist_damping: B of the wrist joints (N m s/rad).
        head_damping: B of the neck joints (N m s/rad).
        stiffness: K of every joint (N m/rad); 0, see above.
    """
    leg_damping: float = 5.0       # hip yaw/roll/pitch, knee
    ankle_damping: float = 1.0
    waist_damping: float = 5.0
    arm_damping: float = 1.0
    wrist_damping: float = 0.1
    head_damping: float = 0.1
    stiffness: float = 0.0


@dc.dataclass
class WbcConfig:
    """The whole-body QP controller (Ch. 3): its rate, solver, weights and
    gains.  The scenario-level ``!WholeBodyQp`` (thor_drake.control.
    controller) adds the behaviour, the estimator and the setpoint
    conditioning.

    Attributes:
        rate_hz: controller rate (Hz): 150 on THOR (Sec. 3.6), 200 in the
            Ch. 4 simulations.
        solver: "quadprog" (default: the Goldfarb-Idnani dual active-set
            method THOR ran as QuadProg++, fed from the program's own
            matrices; the fastest measured, docs/wbc.md), "osqp" (Drake's
            OSQP), "clarabel" (Drake's Clarabel) or "proxsuite" (dense, from
            the program's matrices; optional, ``pip install .[bench]``).
        solver_tolerance: absolute/relative tolerance of OSQP, Clarabel
            and proxsuite.
        solver_max_iter: iteration cap (OSQP/Clarabel).
        friction_coefficient: mu of the friction pyramid (eq. 3.11); 0.6,
            below the cement's 0.8, for margin.
        joint_range_horizon_s: T of eq. 3.14 (Sec. 3.4.4: 0.15 s).
        contact_inset_m: the QP's contact points sit this far inside the
            sole corners (virtual toe/heel contacts, Sec. 3.7), so the
            optimized CoP keeps a margin from the edge where the foot would
            start to tip (1 cm).
        toe_line_half_width_m: a foot on its toe line (the toe-off of
            Sec. 3.5.2, ``TaskReferences.heel_contacts``) has its contact
            points this far either side of the sole's centre line (m).
            0.03: at the sole corners' 0.06 (1 cm inset) the QP put a
            pivoting foot's whole load on one toe point and the pitched
            sole, touching along its toe edge only, rolled about it
            (ankle roll onto its limit, docs/walking.md); at 0.03 the
            sole roll stays within 1.5 deg.
        rho_min_n: lower bound of every pyramid coefficient of a loaded
            corner (N), scaled by the corner's support fraction (so it
            ramps out with an unloading foot): every loaded corner then
            carries at least 4 rho_min / sqrt(1 + mu^2) of normal force,
            which keeps a lightly loaded foot's CoP near its centre.  Not
            in the dissertation (eq. 3.16 has rho >= 0).  The terrain walks
            use 4 N, the minimum of IHMC's momentum-based controller: 55 N
            of a foot's load spread over its corners, so a sole carrying
            65 N cannot put it all on one edge (docs/wbc.md).  0 (the
            default) gives eq. 3.16.
        torque_limit_scale: multiplies the joint effort limits of eq. 3.15
            (1; a test sets it below the gravity load).
        actuator_force_limit_n: f_max of the parallel hip/ankle SEAs
            (Table 2.2: 2225 N peak).  Inf disables those rows.
        dcm_kp: DCM proportional gain k_xi [x, y, z] (Sec. 3.7: 2.5
            horizontal, 7.5 vertical).
        dcm_ki: DCM integral gain k_Xi (Sec. 3.7: 0.75).
        dcm_integral_limit: anti-windup clamp of int(xi_r - xi) dt per axis
            (m s): k_Xi times it bounds the integral's VRP shift to
            k_Xi 0.02 / omega = 4 mm -- enough for the steady-state model
            errors the integral is for (Sec. 3.7), while a 20 N s push does
            not wind it up into a 1 cm overshoot.
        vertical_vrp_limit_m: the largest height (m) of the commanded VRP
            above or below the reference VRP (xi_r - xi_dot_r / (omega -
            omega_dot / omega), eq. 4.10): a saturation of eq. 3.19's
            vertical correction, so that a wrong vertical DCM estimate (a
            sole tipping about a board's edge while the estimator holds its
            corners) cannot swing the vertical force between zero and
            several times the weight.  Not in the dissertation; inf (the
            default) gives eq. 3.19 unchanged.  A deviation d changes the
            vertical force by m (omega^2 - omega_dot) d: 0.15 m is about
            0.18 m g at THOR's omega.  Over 20 debris layouts 0.15 m
            walked as many as inf, 4 (docs/robustness.md).
        angular_momentum_damping: b_k of eq. 3.20 (1/s).  Not given by the
            dissertation (Table 3.1 lists no gain for k_dot); 1 /s lets the
            angular momentum generated by a push decay over ~1 s without
            fighting the linear objective (weighted 10x higher).
        fallback_decay_s: time constant of the fallback torque decay (s).
        max_momentum_error_ratio: a solved QP whose linear momentum rate
            misses the DCM objective by more than this times m g is
            reported inadmissible and triggers the fallback.  The QP itself
            stays feasible whatever the torque limits (contact forces and
            accelerations can always satisfy eqs. 3.13 and 3.18: the
            solution is then "fall"), so this is how limits below the
            gravity load are detected.  0.5 m g is ~8x the largest miss
            seen during a 20 N s push in single support.
        weights: task weights (Table 3.1).
        gains: task gains (Table 3.1, Sec. 3.7).
        low_level: damping/stiffness sent to the station.
    """
    rate_hz: float = 150.0
    solver: str = "quadprog"
    solver_tolerance: float = 1e-5
    solver_max_iter: int = 4000
    friction_coefficient: float = 0.6
    joint_range_horizon_s: float = 0.15
    contact_inset_m: float = 0.01
    toe_line_half_width_m: float = 0.03
    rho_min_n: float = 0.0
    torque_limit_scale: float = 1.0
    actuator_force_limit_n: float = 2225.0
    dcm_kp: list[float] = dc.field(default_factory=lambda: [2.5, 2.5, 7.5])
    dcm_ki: list[float] = dc.field(default_factory=lambda: [0.75, 0.75,
                                                            0.75])
    dcm_integral_limit: float = 0.02
    vertical_vrp_limit_m: float = math.inf
    angular_momentum_damping: float = 1.0
    fallback_decay_s: float = 0.1
    max_momentum_error_ratio: float = 0.5
    weights: WbcWeights = dc.field(default_factory=WbcWeights)
    gains: WbcGains = dc.field(default_factory=WbcGains)
    low_level: LowLevelGains = dc.field(default_factory=LowLevelGains)


def validate_config(cfg: WbcConfig) -> WbcConfig:
    """Range checks (ThorInputError names the field)."""
    def pos(name, v):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ThorInputError(f"controller.{name} must be > 0, got {v!r}")

    def nonneg(name, v):
        if not (isinstance(v, (int, float)) and not math.isnan(v)
                and v >= 0):
            raise ThorInputError(f"controller.{name} must be >= 0, got "
                                 f"{v!r}")
    pos("rate_hz", cfg.rate_hz)
    if cfg.solver not in SOLVERS:
        raise ThorInputError(f"controller.solver must be one of {SOLVERS}, "
                             f"got {cfg.solver!r}")
    pos("solver_tolerance", cfg.solver_tolerance)
    pos("solver_max_iter", cfg.solver_max_iter)
    pos("friction_coefficient", cfg.friction_coefficient)
    pos("joint_range_horizon_s", cfg.joint_range_horizon_s)
    if not (0 <= cfg.contact_inset_m < 0.06):
        raise ThorInputError("controller.contact_inset_m must be in [0, "
                             f"0.06), got {cfg.contact_inset_m!r}")
    if not (isinstance(cfg.toe_line_half_width_m, (int, float))
            and 0 < cfg.toe_line_half_width_m <= 0.07):
        raise ThorInputError("controller.toe_line_half_width_m must be in "
                             f"(0, 0.07], got "
                             f"{cfg.toe_line_half_width_m!r}")
    nonneg("rho_min_n", cfg.rho_min_n)
    nonneg("torque_limit_scale", cfg.torque_limit_scale)
    pos("actuator_force_limit_n", cfg.actuator_force_limit_n)
    nonneg("dcm_integral_limit", cfg.dcm_integral_limit)
    v = cfg.vertical_vrp_limit_m
    if not (isinstance(v, (int, float)) and not math.isnan(v) and v > 0):
        raise ThorInputError("controller.vertical_vrp_limit_m must be > 0 "
                             f"(inf: no limit), got {v!r}")
    nonneg("angular_momentum_damping", cfg.angular_momentum_damping)
    pos("fallback_decay_s", cfg.fallback_decay_s)
    pos("max_momentum_error_ratio", cfg.max_momentum_error_ratio)
    for name in ("dcm_kp", "dcm_ki"):
        v = getattr(cfg, name)
        if len(v) != 3 or not all(math.isfinite(x) and x >= 0 for x in v):
            raise ThorInputError(f"controller.{name} must be 3 gains >= 0")
    for f in dc.fields(WbcWeights):
        nonneg(f"weights.{f.name}", getattr(cfg.weights, f.name))
    pos("weights.qdd_regularization", cfg.weights.qdd_regularization)
    pos("weights.rho_regularization", cfg.weights.rho_regularization)
    for f in dc.fields(WbcGains):
        v = getattr(cfg.gains, f.name)
        for x in (v if isinstance(v, list) else [v]):
            nonneg(f"gains.{f.name}", x)
        if isinstance(v, list) and len(v) != 3:
            raise ThorInputError(f"controller.gains.{f.name} must have 3 "
                                 "entries")
    for f in dc.fields(LowLevelGains):
        nonneg(f"low_level.{f.name}", getattr(cfg.low_level, f.name))
    return cfg


def friction_basis(mu: float) -> np.ndarray:
    """beta_c (3 x 4) of eq. 3.11: unit edges of the inscribed pyramid."""
    n = np.array([0.0, 0.0, 1.0])
    cols = [n + mu * t for t in (np.array([1.0, 0, 0]),
                                 np.array([-1.0, 0, 0]),
                                 np.array([0, 1.0, 0]),
                                 np.array([0, -1.0, 0]))]
    return np.array(cols).T / math.sqrt(1.0 + mu * mu)


def _clip(x, limit):
    """np.clip(x, -limit, limit) (same values; cheaper on 3-vectors)."""
    return np.minimum(np.maximum(x, -limit), limit)


def skew(r) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]],
                     [-r[1], r[0], 0.0]])


# ---------------------------------------------------------------------------
# Controller model: dynamics terms at the estimated state
# ---------------------------------------------------------------------------
@dataclass
class DynamicsTerms:
    """Everything the QP needs at one state (controller model, world).

    The sole-frame terms ``J_foot``, ``Jdot_v_foot``, ``X_foot`` and
    ``V_foot`` (only the swing-foot and foot-hold tasks use them) are
    computed on first use, at this state: a double-support tick does not
    compute them."""
    M: np.ndarray            # (36, 36)
    C: np.ndarray            # (36,) C(q, v) v - tau_g  (eq. 3.1's C)
    A: np.ndarray            # (6, 36) centroidal momentum matrix [k; l]
    Adot_v: np.ndarray       # (6,)
    h: np.ndarray            # (6,) A v
    com: np.ndarray          # (3,)
    com_dot: np.ndarray      # (3,)
    Jc: np.ndarray           # (24, 36) corner Jacobians (left 4, right 4)
    Jcdot_v: np.ndarray      # (24,)
    p_corners: np.ndarray    # (8, 3) corner positions in world
    R_pelvis: np.ndarray     # (3, 3)
    q: np.ndarray            # (30,) joint positions, port order
    v: np.ndarray            # (36,) generalized velocity
    qj: np.ndarray           # (30,) joint velocities, port order
    #: (controller model, state x) the sole-frame terms are computed from.
    source: tuple = dc.field(default=None, repr=False)
    _feet: tuple = dc.field(default=None, repr=False)

    def _foot_terms(self):
        if self._feet is None:
            model, x = self.source
            self._feet = model.foot_terms(x)
        return self._feet

    @property
    def J_foot(self) -> list:
        """2 x (6, 36): sole-frame origin Jacobian [w; v]."""
        return self._foot_terms()[0]

    @property
    def Jdot_v_foot(self) -> list:
        """2 x (6,): its bias acceleration."""
        return self._foot_terms()[1]

    @property
    def X_foot(self) -> list:
        """2 x (R (3, 3), p (3,)): sole-frame pose."""
        return self._foot_terms()[2]

    @property
    def V_foot(self) -> list:
        """2 x (6,): sole-frame velocity [w; v]."""
        return self._foot_terms()[3]


class ControllerModel:
    """The 30-actuated controller model (hands welded, nv 36) and its
    context, used as a per-call cache only (set from the given state on
    every call).

    ``model_error`` (a :class:`thor_drake.control.model_error.ModelError`;
    None or all zero: the plant's parameters) sets the links' masses,
    inertias and centres of mass apart from the plant's.  They are context
    parameters: every context of the model comes from :meth:`new_context`
    (``plant.CreateDefaultContext()`` would have the plant's)."""

    def __init__(self, corners=None, model_error=None):
        from pydrake.multibody.plant import MultibodyPlant

        from thor_drake import model
        from thor_drake.control import model_error as me

        self.plant = MultibodyPlant(0.0)
        self.instance = mi = model.add_thor(self.plant, "controller")
        self.plant.Finalize()
        self.model_error = model_error
        #: Per link with mass > 0: its LinkError ([] without model error).
        self.link_errors = []
        self._inertias = []
        if model_error is not None and model_error.active:
            me.validate_model_error(model_error)
            bodies = [self.plant.get_body(b)
                      for b in self.plant.GetBodyIndices(mi)]
            self.link_errors = me.draw_link_errors(model_error, bodies)
            by_name = {b.name(): b for b in bodies}
            self._inertias = [
                (by_name[e.body], me.spatial_inertia(by_name[e.body], e))
                for e in self.link_errors]
        self.context = self.new_context()
        self.corners = SOLE_CORNERS if corners is None else corners
        self.joint_map = model.JointMap.make(self.plant)
        p = self.plant
        self.nq, self.nv = p.num_positions(), p.num_velocities()
        self.pelvis = p.GetBodyByName(cv.PELVIS_BODY)
        self.base_v = self.pelvis.floating_velocities_start_in_v()
        self.base_q = self.pelvis.floating_positions_start()
        if self.base_v != 0:
            raise ThorInputError("controller model: base velocities must "
                                 "come first")
        self.sole_body = [p.GetBodyByName(cv.SOLE_BODIES[f]).body_frame()
                          for f in cv.FEET]
        self.sole_frame = [p.GetFrameByName(f"{cv.SOLE_BODIES[f]}_frame")
                           for f in cv.FEET]
        self.mass = p.CalcTotalMass(self.context)
        self.qi = self.joint_map.q_index
        self.vi = self.joint_map.v_index
        self.effort = self.joint_map.effort.copy()
        self.lower = self.joint_map.lower.copy()
        self.upper = self.joint_map.upper.copy()
        self._setup_fast_path()

    def default_state(self, q_joints=None) -> np.ndarray:
        """Standing state (soles at z = 0) in the controller model's x."""
        from thor_drake import model

        ctx = self.new_context()
        model.set_standing_state(self.plant, ctx, q_joints)
        return self.plant.GetPositionsAndVelocities(ctx).copy()

    def new_context(self):
        """A default context of :attr:`plant` with the model's link
        parameters (the plant's, or those of ``model_error``)."""
        ctx = self.plant.CreateDefaultContext()
        for body, M_BBo_B in self._inertias:
            body.SetSpatialInertiaInBodyFrame(ctx, M_BBo_B)
        return ctx

    def _setup_fast_path(self):
        """Constants of :meth:`terms`: the Jacobian arguments."""
        from pydrake.multibody.tree import JacobianWrtVariable

        self._kV = JacobianWrtVariable.kV
        self._W = self.plant.world_frame()
        self._zero3 = np.zeros(3)
        self._X = np.eye(6)
        p = self.plant
        self._g_W = p.gravity_field().gravity_vector()
        # tau_g = M[3:6]^T g (terms) needs the base's linear velocity in
        # world axes at the pelvis origin: checked at a rotated, moved
        # posture with bent joints.
        ctx = self.new_context()
        q = p.GetPositions(ctx)
        q[self.base_q:self.base_q + 4] = [0.9, 0.1, -0.3, 0.3]
        q[self.base_q:self.base_q + 4] /= np.linalg.norm(
            q[self.base_q:self.base_q + 4])
        q[self.base_q + 4:self.base_q + 7] = [0.3, -0.2, 0.9]
        q[self.qi] = np.clip(0.3 * np.sin(np.arange(len(self.qi)) + 1.0),
                             self.lower, self.upper)
        p.SetPositions(ctx, q)
        tau_g = p.CalcGravityGeneralizedForces(ctx)
        err = np.abs(tau_g - self._g_W @ p.CalcMassMatrix(ctx)[3:6]).max()
        if not err <= 1e-9 * max(1.0, np.abs(tau_g).max()):
            raise ThorInputError("controller model: gravity forces are not "
                                 "M[3:6]^T g (base velocity layout)")

    @property
    def corners(self) -> np.ndarray:
        """(3, 4) contact points of each sole, in the sole body frame.
        Assigning copies them (read-only: an in-place change would not
        reach :meth:`terms`' per-foot point arrays)."""
        return self._corners

    @corners.setter
    def corners(self, c):
        c = np.array(c, float)
        c.flags.writeable = False
        self._corners = c
        self._pts = (c, c)

    def foot_offsets(self, points) -> np.ndarray:
        """(2, 3, 5) per-sole offsets for :meth:`terms`: each foot's four
        contact points ``points`` (2, 3, 4, sole body frame) and the
        sole-frame origin.  Built once per contact layout by the caller
        (a moved point changes its Jacobian and its wrench lever)."""
        pts = np.empty((2, 3, 5))
        pts[:, :, 0:4] = np.asarray(points, float)
        pts[:, :, 4] = SOLE_FRAME_OFFSET
        return pts

    def terms(self, x: np.ndarray, offsets=None) -> DynamicsTerms:
        """Dynamics terms at ``x`` (one SetPositionsAndVelocities; per sole
        the translational Jacobian, bias acceleration and positions of its
        four contact points, each one plant call; the sole-frame terms on
        first use, :meth:`foot_terms`).  ``offsets``: None (both soles'
        points are ``corners``) or a :meth:`foot_offsets` array (per-foot
        contact points)."""
        p, ctx = self.plant, self.context
        kV, W = self._kV, self._W
        x = np.array(x, float)
        p.SetPositionsAndVelocities(ctx, x)
        v = x[self.nq:]
        M = p.CalcMassMatrix(ctx)
        Cv = p.CalcBiasTerm(ctx)
        # tau_g = sum_i J_i^T m_i g = (m J_com)^T g = M[3:6]^T g: the base
        # linear rows of M are m J_com (world-axis base velocity, checked
        # against CalcGravityGeneralizedForces in __init__).
        C = Cv - np.dot(self._g_W, M[3:6])
        com = p.CalcCenterOfMassPositionInWorld(ctx)
        X_WP = self.pelvis.EvalPoseInWorld(ctx).GetAsMatrix34()
        r = com - X_WP[:, 3]
        # X = [[I, -[r]x], [0, I]], written in place.
        X = self._X
        X[0, 4], X[0, 5] = r[2], -r[1]
        X[1, 3], X[1, 5] = -r[2], r[0]
        X[2, 3], X[2, 4] = r[1], -r[0]
        # np.dot, not @: the same BLAS call, less overhead on small arrays.
        A = np.dot(X, M[0:6, :])
        Adot_v = np.dot(X, Cv[0:6])
        h = np.dot(A, v)
        pts = self._pts if offsets is None else (offsets[0][:, 0:4],
                                                 offsets[1][:, 0:4])
        Jc = np.empty((2 * 3 * 4, self.nv))
        Jcd = np.empty((2, 4, 3))
        pc = np.empty((2, 4, 3))
        for k in range(2):
            fb, pk = self.sole_body[k], pts[k]
            # Rows [x y z] per point.
            Jc[12 * k:12 * k + 12] = p.CalcJacobianTranslationalVelocity(
                ctx, kV, fb, pk, W, W)
            Jcd[k] = p.CalcBiasTranslationalAcceleration(ctx, kV, fb, pk, W,
                                                         W).T
            pc[k] = p.CalcPointsPositions(ctx, fb, pk, W).T
        return DynamicsTerms(
            M=M, C=C, A=A, Adot_v=Adot_v, h=h, com=com,
            com_dot=h[3:6] / self.mass, Jc=Jc, Jcdot_v=Jcd.reshape(24),
            p_corners=pc.reshape(8, 3), R_pelvis=X_WP[:, 0:3],
            q=x[self.qi], v=v, qj=v[self.vi], source=(self, x))

    def foot_terms(self, x: np.ndarray):
        """(J_foot, Jdot_v_foot, X_foot, V_foot) of both sole frames at
        ``x`` (see :class:`DynamicsTerms`); per sole one spatial
        Jacobian, one bias acceleration and one pose."""
        p, ctx = self.plant, self.context
        kV, W, zero3 = self._kV, self._W, self._zero3
        if not np.array_equal(p.GetPositionsAndVelocities(ctx), x):
            p.SetPositionsAndVelocities(ctx, x)
        J, Jd, X_foot = [], [], []
        for sf in self.sole_frame:
            J.append(p.CalcJacobianSpatialVelocity(ctx, kV, sf, zero3, W, W))
            Jd.append(p.CalcBiasSpatialAcceleration(
                ctx, kV, sf, zero3, W, W).get_coeffs())
            X_WF = sf.CalcPoseInWorld(ctx).GetAsMatrix34()
            X_foot.append((X_WF[:, 0:3], X_WF[:, 3]))
        v = x[self.nq:]
        return J, Jd, X_foot, [J[0] @ v, J[1] @ v]


# ---------------------------------------------------------------------------
# The QP
# ---------------------------------------------------------------------------
@dataclass
class WbcSolution:
    """One QP solution.  ``f`` is (8, 3) world contact forces."""
    success: bool
    qdd: np.ndarray
    rho: np.ndarray
    f: np.ndarray
    tau: np.ndarray
    solve_s: float
    status: str


class WbcProblem:
    """The QP of eqs. 3.12-3.16, built once, updated in place per tick.

    Usage: ``update(terms, task_rows, contact_upper)`` then ``solve()``.
    ``task_rows`` is a list of (J (k x 36), r (k,), w (k,)) with
    r = b - Jdot v (eq. 3.17): the cost is sum w (r - J qdd)^2.

    The MathematicalProgram ``prog`` is the formulation: one quadratic
    cost, one linear equality (eq. 3.13), one linear constraint (eq. 3.15
    and the actuator forces) and one bounding box (eqs. 3.14, 3.16), each
    bound to all of x in order.  ``update`` writes the tick's coefficients
    into fixed buffers (``_Q``, ``_b``; ``_Aeq``, ``_beq``; ``_L``,
    ``_lo``, ``_hi``; ``_lb``, ``_ub``), which are exactly the arguments
    of the bindings' UpdateCoefficients / set_bounds.  OSQP, Clarabel and
    proxsuite: the buffers go into the program every tick and the program
    is solved (proxsuite from its read-back matrices).  quadprog: the
    solve takes the same buffers through a layout cached per pattern of
    pinned bounds (:class:`CachedQuadprog`), and the program is brought up
    to date from them when it is read (``prog``, ``cost``, ``eq``,
    ``lin``, ``box``, ``dense_matrices``), so whoever reads it sees the
    QP of the last update (tests/test_wbc.py checks that the cached
    quadprog arrays equal the layout of the program's own matrices).
    """

    def __init__(self, cfg: WbcConfig, cm: ControllerModel):
        from pydrake.solvers import MathematicalProgram

        self.cfg = cfg
        self.cm = cm
        nv = cm.nv
        self.nv = nv
        self.nx = nv + NUM_CONTACTS * BASIS
        self.beta = friction_basis(cfg.friction_coefficient)
        # Upper bound of a fully loaded corner's pyramid coefficients (N).
        self.rho_max = 2.0 * cm.mass * GRAVITY
        # Block-diagonal basis for all 8 points: (24, 32).
        self.Beta = np.kron(np.eye(NUM_CONTACTS), self.beta)
        self._beta_tiled = np.tile(self.beta, NUM_CONTACTS)
        self._prog = MathematicalProgram()
        self.x = self._prog.NewContinuousVariables(self.nx, "x")
        nx = self.nx
        self._cost = self._prog.AddQuadraticCost(
            np.eye(nx), np.zeros(nx), self.x, is_convex=True)
        self._eq = self._prog.AddLinearEqualityConstraint(
            np.zeros((6, nx)), np.zeros(6), self.x)
        # Actuator-force rows for the parallel pairs (hip yaw-roll, ankle
        # pitch-roll) from the SEA mechanism geometry.
        self.pairs = self._parallel_pairs()
        self.n_ineq = cv.NUM_CONTROLLED + 2 * len(self.pairs)
        self._lin = self._prog.AddLinearConstraint(
            np.zeros((self.n_ineq, nx)), np.full(self.n_ineq, -np.inf),
            np.full(self.n_ineq, np.inf), self.x)
        self._box = self._prog.AddBoundingBoxConstraint(
            np.full(nx, -np.inf), np.full(nx, np.inf), self.x)
        self._stale = False
        self.last_x = None
        self.last_result = None
        W = cfg.weights
        self._Q0 = np.diag(np.concatenate([
            np.full(nv, 2.0 * W.qdd_regularization),
            np.full(nx - nv, 2.0 * W.rho_regularization)]))
        self._setup_solver()
        self.terms = None
        self.leg_actuation = None
        try:
            from thor_drake.actuation.mechanisms import make_leg_actuation

            self.leg_actuation = make_leg_actuation()
        except Exception:  # pragma: no cover - module being written
            self.leg_actuation = None
        self._setup_buffers()

    # -- the program (brought up to date from the buffers when read) --------
    @property
    def prog(self):
        """The MathematicalProgram, holding the last update's QP."""
        self._sync()
        return self._prog

    @property
    def cost(self):
        self._sync()
        return self._cost

    @property
    def eq(self):
        self._sync()
        return self._eq

    @property
    def lin(self):
        self._sync()
        return self._lin

    @property
    def box(self):
        self._sync()
        return self._box

    def _sync(self):
        """Writes the coefficient buffers into the program's bindings (one
        call per binding) if an update has not reached it yet."""
        if not self._stale:
            return
        self._cost.evaluator().UpdateCoefficients(self._Q, self._b, 0.0,
                                                  True)
        self._eq.evaluator().UpdateCoefficients(self._Aeq, self._beq)
        self._lin.evaluator().UpdateCoefficients(self._L, self._lo,
                                                 self._hi)
        self._box.evaluator().set_bounds(self._lb, self._ub)
        self._stale = False

    def _parallel_pairs(self):
        """[(port index a, port index b)] of the parallel pairs."""
        out = []
        if not math.isfinite(self.cfg.actuator_force_limit_n):
            return out
        for name, (a, b) in cv.PARALLEL_PAIRS.items():
            out.append((cv.index_of(a), cv.index_of(b)))
        return out

    def _setup_solver(self):
        from pydrake.solvers import (ClarabelSolver, OsqpSolver,
                                     SolverOptions)

        from pydrake.solvers import SolutionResult

        cfg = self.cfg
        self.options = SolverOptions()
        self.dense = None
        self._ok_status = str(SolutionResult.kSolutionFound)
        # quadprog reads the buffers; every other solver the program.
        self._eager_sync = cfg.solver != "quadprog"
        if cfg.solver == "osqp":
            self.solver = OsqpSolver()
            sid = self.solver.solver_id()
            # scaling 0: OSQP's Ruiz equilibration of this problem (mass
            # matrix rows next to 1e4-weighted contact rows) slows ADMM
            # (125 iterations median vs 25 on `bench wbc`) and leaves the
            # polish step unsuccessful, so the answer was the unpolished
            # ADMM iterate (leg torques ~0.5 N m off the exact optimum).
            # Unscaled, the polish succeeds: same optimum as quadprog to
            # 1e-11 N m, solve 0.81 -> 0.35 ms (docs/wbc.md, "Solvers").
            # eps stays solver_tolerance (1e-5): at 1e-6 the polish also
            # finds the optimum while a foot unloads, but there OSQP needs
            # ~6x the iterations (stand_single solve p99 1.7 -> 7.7 ms).
            for k, v in (("eps_abs", cfg.solver_tolerance),
                         ("eps_rel", cfg.solver_tolerance),
                         ("max_iter", int(cfg.solver_max_iter)),
                         ("polishing", 1),
                         ("scaling", 0)):
                self.options.SetOption(sid, k, v)
        elif cfg.solver == "clarabel":
            self.solver = ClarabelSolver()
            sid = self.solver.solver_id()
            for k in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
                self.options.SetOption(sid, k, cfg.solver_tolerance)
            self.options.SetOption(sid, "max_iter",
                                   int(cfg.solver_max_iter))
        else:
            self.solver = None
            try:
                if cfg.solver == "proxsuite":
                    import proxsuite  # noqa: F401
                else:
                    import quadprog  # noqa: F401
            except ImportError:
                raise ThorInputError(
                    f"controller.solver {cfg.solver!r} needs the optional "
                    f"package {cfg.solver} (pip install .[bench])") from None

    def _setup_buffers(self):
        """Coefficient buffers written in place every tick (Drake copies
        them in UpdateCoefficients / set_bounds), the constant parts set
        once, and the index arrays of the parallel-pair rows.  The rows
        [Aeq; L] share one array and the bounds [beq, lo, hi, lb, ub] one
        vector, so the quadprog layout gathers each in one call."""
        cm, nv, nx = self.cm, self.nv, self.nx
        n = cv.NUM_CONTROLLED
        ni = self.n_ineq
        self._Q = self._Q0.copy()
        self._Qv = self._Q[:nv, :nv]
        self._q0_diag = np.diag(self._Q0)[:nv].copy()
        # The diagonal of the qdd block, as a view.
        self._Qv_diag = self._Q.reshape(-1)[::nx + 1][:nv]
        self._b = np.zeros(nx)
        self._b_v = self._b[:nv]
        self._rows = np.zeros((6 + ni, nx))
        self._Aeq = self._rows[:6]
        self._L = self._rows[6:]
        self._Aeq[3:6, nv:] = -self._beta_tiled
        # Aeq[0:3, rho] as (3, 8 contacts, 4 edges), a view.
        self._Aeq_top = self._Aeq[0:3, nv:].reshape(3, NUM_CONTACTS, BASIS)
        self._bounds = np.zeros(6 + 2 * ni + 2 * nx)
        o = np.cumsum([0, 6, ni, ni, nx, nx])
        self._beq, self._lo, self._hi, self._lb, self._ub = (
            self._bounds[o[i]:o[i + 1]] for i in range(5))
        self._lb[:] = -np.inf
        self._ub[:] = np.inf
        self._lb[nv:] = 0.0
        self._ub_rho = self._ub[nv:].reshape(NUM_CONTACTS, BASIS)
        self._lb_rho = self._lb[nv:].reshape(NUM_CONTACTS, BASIS)
        self._w_g = np.array([0, 0, 0, 0, 0, -cm.mass * GRAVITY])
        # r x beta_j is linear in r: skew(r) @ beta = sum_k r_k E_k beta.
        E = np.zeros((3, 3, 3))
        for k in range(3):
            e = np.zeros(3)
            e[k] = 1.0
            E[k] = skew(e)
        self._E_beta = (E @ self.beta).reshape(3, 3 * BASIS)
        self._neg_Beta = -self.Beta
        self._JcT_beta = np.empty((nv, NUM_CONTACTS * BASIS))
        self._lim = cm.effort * self.cfg.torque_limit_scale
        self._neg_lim = -self._lim
        T = self.cfg.joint_range_horizon_s
        self._range_T = T
        self._range_k = 2.0 / T ** 2
        self._t0 = np.zeros(n)
        self._pa = np.array([a for a, _ in self.pairs], int)
        self._pb = np.array([b for _, b in self.pairs], int)
        self._rows_a = n + 2 * np.arange(len(self.pairs))
        self._rows_b = self._rows_a + 1
        # Pair rows = K @ torque rows, K (2 pairs, n) with the entries of
        # J_l^-T at (row a, a), (a, b), (b, a), (b, b) of each pair.
        k = len(self.pairs)
        self._K = np.zeros((2 * k, n))
        ra, rb = 2 * np.arange(k), 2 * np.arange(k) + 1
        pa, pb = self._pa, self._pb
        self._K_flat = np.concatenate([ra * n + pa, ra * n + pb,
                                       rb * n + pa, rb * n + pb])
        # Entries of the leg-actuation Jacobian (12 x 12, flat) read per
        # tick: [j11, j12, j21, j22] of every pair.
        self._J_flat = np.concatenate([pa * 12 + pa, pa * 12 + pb,
                                       pb * 12 + pa, pb * 12 + pb])
        self._pair_ok = self.leg_actuation is not None and bool(
            np.all(self._pb < 12))

    # -- matrices ----------------------------------------------------------
    def contact_wrench_map(self, terms: DynamicsTerms) -> np.ndarray:
        """G (6 x 32): sum_c W_c beta_c rho_c about the CoM, [k; l]."""
        G = np.empty((6, NUM_CONTACTS * BASIS))
        G[0:3] = self._wrench_top(terms)
        G[3:6] = self._beta_tiled
        return G

    def _wrench_top(self, terms: DynamicsTerms) -> np.ndarray:
        """(3, 32): column (c, j) = r_c x beta_j, r_c = p_c - p_com."""
        r = terms.p_corners - terms.com                  # (8, 3)
        top = (r @ self._E_beta).reshape(NUM_CONTACTS, 3, BASIS)
        return top.transpose(1, 0, 2).reshape(3, -1)

    def update(self, terms: DynamicsTerms, task_rows, contact_upper):
        """Writes every coefficient for this tick (no new program).

        Args:
            terms: dynamics terms at the estimated state.
            task_rows: [(J, r, w)] (eq. 3.17 rows, r = b - Jdot v).
            contact_upper: (8,) upper bound of each corner's rho entries
                (0 for inactive corners).
        """
        cfg, cm, nv = self.cfg, self.cm, self.nv
        self.terms = terms
        J = np.concatenate([t[0] for t in task_rows], axis=0)
        r = np.concatenate([t[1] for t in task_rows])
        w = np.concatenate([t[2] for t in task_rows])
        JW = J.T * w
        # Q = Q0 + 2 J^T W J (Q0 diagonal; its rho block is constant),
        # written as P + P^T: exactly symmetric, so it is bit for bit what
        # the cost binding stores (Drake keeps (Q + Q^T) / 2).
        P = np.dot(JW, J)
        np.add(P, P.T, out=self._Qv)
        self._Qv_diag += self._q0_diag
        np.multiply(np.dot(JW, r), -2.0, out=self._b_v)
        if cfg.weights.cop_regularization > 0.0:
            self._cop_regularization(terms, self._Q)
        # (eq. 3.13): A qdd - G rho = w_g - Adot v.
        Aeq = self._Aeq
        Aeq[:, :nv] = terms.A
        rc = terms.p_corners - terms.com                 # (8, 3)
        np.negative(np.dot(rc, self._E_beta).reshape(
            NUM_CONTACTS, 3, BASIS).transpose(1, 0, 2), out=self._Aeq_top)
        np.subtract(self._w_g, terms.Adot_v, out=self._beq)
        # (eq. 3.15) via (eq. 3.18): tau = [M qdd + C - J_c^T Beta rho]_vi,
        # and |J_l^-T tau| <= f_max.
        vi = cm.vi
        n = cv.NUM_CONTROLLED
        L = self._L
        L[:n, :nv] = terms.M[vi]
        np.dot(terms.Jc.T, self._neg_Beta, out=self._JcT_beta)
        L[:n, nv:] = self._JcT_beta[vi]
        t0 = self._t0
        t0[:] = terms.C[vi]
        lo, hi = self._lo, self._hi
        np.subtract(self._neg_lim, t0, out=lo[:n])
        np.subtract(self._lim, t0, out=hi[:n])
        if self.pairs:
            # Row pair i = J_l^-T (2x2, explicit inverse) times the pair's
            # torque rows: [[c11, c12], [c21, c22]] @ [L_a; L_b].
            K = self._K
            K.reshape(-1)[self._K_flat] = self._pair_inverse_transposes(
                terms.q)
            np.dot(K, L[:n], out=L[n:])
            f0 = np.dot(K, t0)
            fmax = cfg.actuator_force_limit_n
            np.subtract(-fmax, f0, out=lo[n:])
            np.subtract(fmax, f0, out=hi[n:])
        # (eq. 3.14) joint range, (eq. 3.16) rho >= 0.
        s = terms.q + self._range_T * terms.qj
        k = self._range_k
        self._lb[vi] = (cm.lower - s) * k
        self._ub[vi] = (cm.upper - s) * k
        self._ub_rho[:] = np.asarray(contact_upper, float)[:, None]
        if cfg.rho_min_n > 0.0:
            np.multiply(self._ub_rho, cfg.rho_min_n / self.rho_max,
                        out=self._lb_rho)
        self._stale = True
        if self._eager_sync:
            self._sync()

    def _cop_regularization(self, terms: DynamicsTerms, Q):
        """Writes the rho block of Q: lambda_rho plus, per foot, 2 w
        A_k^T A_k, with A_k (2 x 16) the x and y moments of the foot's
        corner forces about the centre of its contact points (exactly
        symmetric, as the cost binding stores it)."""
        nv = self.nv
        n = 4 * BASIS
        w2 = 2.0 * self.cfg.weights.cop_regularization
        Qr = Q[nv:, nv:]
        Qr[...] = self._Q0[nv:, nv:]
        for k in range(2):
            p = terms.p_corners[4 * k:4 * k + 4]
            r = p - p.mean(axis=0)
            top = (r @ self._E_beta).reshape(4, 3, BASIS)
            A = top[:, 0:2, :].transpose(1, 0, 2).reshape(2, n)
            P = np.dot(A.T, A)
            Qr[n * k:n * k + n, n * k:n * k + n] += w2 * 0.5 * (P + P.T)

    def _pair_inverse_transposes(self, q_ports):
        """(4 pairs,) entries [c11, c12, c21, c22] (each one per pair) of
        J_l^-T per parallel pair at the current joint angles (explicit
        2x2 inverses of the pair blocks of the leg-actuation Jacobian)."""
        if not self._pair_ok:
            return np.zeros(4 * len(self.pairs))
        J = self.leg_actuation.jacobian(np.asarray(q_ports[:12], float))
        j = J.reshape(-1)[self._J_flat].reshape(4, -1)
        j11, j12, j21, j22 = j
        det = j11 * j22 - j12 * j21
        # inv(J)^T = [[j22, -j21], [-j12, j11]] / det
        return (j[::-1] * self._inv_sign / det).reshape(-1)

    _inv_sign = np.array([[1.0], [-1.0], [-1.0], [1.0]])

    # -- dense matrices from the program itself ------------------------------
    def dense_matrices(self):
        """(H, g, Aeq, beq, C, l, u, lb, ub) read back from the program's
        bindings: 0.5 x'Hx + g'x, Aeq x = beq, l <= C x <= u,
        lb <= x <= ub."""
        c = self.cost.evaluator()
        e = self.eq.evaluator()
        li = self.lin.evaluator()
        bb = self.box.evaluator()
        return (c.Q(), c.b(), e.GetDenseA(), e.lower_bound(),
                li.GetDenseA(), li.lower_bound(), li.upper_bound(),
                bb.lower_bound(), bb.upper_bound())

    def solve(self) -> WbcSolution:
        cfg = self.cfg
        t0 = time.perf_counter()
        if cfg.solver in ("osqp", "clarabel"):
            result = self.solver.Solve(self._prog, self.last_x,
                                       self.options)
            self.last_result = result      # solver details (bench wbc)
            ok = result.is_success()
            # self.x is every decision variable of the program, in order,
            # so the raw solution vector is GetSolution(self.x).
            x = result.get_x_val() if ok else None
            status = (self._ok_status if ok
                      else str(result.get_solution_result()))
        elif cfg.solver == "proxsuite":
            ok, x, status = self._solve_proxsuite()
        else:
            ok, x, status = self._solve_quadprog()
        dt = time.perf_counter() - t0
        return self._solution(ok, x, dt, status)

    def _solution(self, ok, x, dt, status):
        nv = self.nv
        if not ok or x is None or not np.isfinite(x).all():
            nan = np.full(self.nx, np.nan)
            return WbcSolution(False, nan[:nv], nan[nv:],
                               np.full((NUM_CONTACTS, 3), np.nan),
                               np.full(cv.NUM_CONTROLLED, np.nan), dt,
                               status if not ok else "non-finite output")
        self.last_x = x
        rho = x[nv:]
        # (eq. 3.18): the torque rows of L are [T_q, T_rho].
        tau = np.dot(self._L[:cv.NUM_CONTROLLED], x) + self._t0
        f = np.dot(self.Beta, rho).reshape(NUM_CONTACTS, 3)     # (eq. 3.11)
        return WbcSolution(True, x[:nv], rho, f, tau, dt, status)

    def _solve_proxsuite(self):
        from proxsuite import proxqp

        H, g, Aeq, beq, C, l, u, lb, ub = self.dense_matrices()
        if self.dense is None:
            qp = proxqp.dense.QP(self.nx, Aeq.shape[0], C.shape[0], True)
            qp.settings.eps_abs = self.cfg.solver_tolerance
            qp.settings.initial_guess = \
                proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            qp.init(H, g, Aeq, beq, C, l, u, lb, ub)
            self.dense = qp
        else:
            self.dense.update(H, g, Aeq, beq, C, l, u, lb, ub)
        self.dense.solve()
        ok = self.dense.results.info.status == proxqp.PROXQP_SOLVED
        return ok, self.dense.results.x.copy(), str(
            self.dense.results.info.status)

    def _solve_quadprog(self):
        if self.dense is None:
            self.dense = CachedQuadprog(self)
        return self.dense.solve()


def _layout_masks(l, u, lb, ub):
    """(el, eb, fl, fu, bl, bu) of the quadprog layout: pinned rows
    (l == u) and bounds, then the finite one-sided ones."""
    el, eb = l == u, lb == ub          # pinned rows -> equalities
    fl, fu = np.isfinite(l) & ~el, np.isfinite(u) & ~el
    bl, bu = np.isfinite(lb) & ~eb, np.isfinite(ub) & ~eb
    return el, eb, fl, fu, bl, bu


class CachedQuadprog:
    """quadprog on the coefficient buffers of a :class:`WbcProblem`, with
    the constraint layout of :class:`DenseQuadprog` (same columns in the
    same order, the same ``meq``) built once per pattern of pinned
    bounds and kept.

    The pattern can only change through the box bounds: which rows of L
    have finite or equal l, u depends on the torque limits and f_max, and
    which joint bounds are finite on the joint limits, all constants of
    the config and the model; so ``lb == ub`` (the rho of an unloaded
    corner, pinned to 0 <= rho <= 0) is the key.  Per tick the general
    columns are [Aeq; L] rows gathered into the stored matrix (the
    identity columns of the bounds are written when the layout is built)
    and the right side is one gather of [beq, lo, hi, lb, ub] times the
    column signs.

    G is handed over factorized (quadprog's ``factorized=True``: its
    argument is R^-1 with G = R'R).  G = blockdiag(Q_qdd, Q_rho): no task
    row involves rho, so Q_rho is the constant 2 lambda_rho I (with the
    CoP regularization on, two 16 x 16 blocks factored per tick) and
    R^-1 = blockdiag(inverse Cholesky factor of the 36 x 36 Q_qdd,
    (2 lambda_rho)^-1/2 I) -- the factorization quadprog would do on the
    68 x 68 G, done on the block that changes.
    """

    #: Most layouts kept (one per pinned pattern; a walk has a few).
    MAX_LAYOUTS = 64

    def __init__(self, problem: WbcProblem):
        import quadprog
        from scipy.linalg.lapack import dpotrf, dtrtri

        self._solve_qp = quadprog.solve_qp
        self._dpotrf, self._dtrtri = dpotrf, dtrtri
        self.p = problem
        nv, nx = problem.nv, problem.nx
        self._layouts = {}
        self._meq = None
        # update() writes the qdd block of Q; the rho block stays the
        # regularisation Q0 unless the CoP regularization is on (then
        # arrays() factors it every tick).
        q0 = np.diag(problem._Q0)
        self._Rinv = np.zeros((nx, nx))
        self._Rinv[nv:, nv:] = np.diag(1.0 / np.sqrt(q0[nv:]))
        self._Rinv_v = self._Rinv[:nv, :nv]
        self._a = np.zeros(nx)

    def _layout(self, key):
        p = self.p
        nv, nx, ni = p.nv, p.nx, p.n_ineq
        el, eb, fl, fu, bl, bu = _layout_masks(p._lo, p._hi, p._lb, p._ub)
        counts = [6, el.sum(), eb.sum(), fl.sum(), fu.sum(), bl.sum(),
                  bu.sum()]
        e = np.concatenate([[0], np.cumsum(counts)]).astype(int)
        Ct = np.zeros((nx, e[-1]), order="F")
        I = np.eye(nx)
        Ct[:, e[2]:e[3]] = I[eb].T
        Ct[:, e[5]:e[6]] = I[bl].T
        Ct[:, e[6]:e[7]] = -I[bu].T
        # Row blocks of [Aeq; L] (row 6 + i is L row i): (columns, rows,
        # negated), a slice where the rows are consecutive.
        blocks = []
        for (c0, c1), rows, neg in (
                ((e[0], e[1]), np.arange(6), False),
                ((e[1], e[2]), 6 + np.flatnonzero(el), False),
                ((e[3], e[4]), 6 + np.flatnonzero(fl), False),
                ((e[4], e[5]), 6 + np.flatnonzero(fu), True)):
            if rows.size == 0:
                continue
            if rows[-1] - rows[0] + 1 == rows.size:
                rows = slice(int(rows[0]), int(rows[-1]) + 1)
            blocks.append((slice(int(c0), int(c1)), rows, neg))
        # Right side: offsets of beq, lo, hi, lb, ub in p._bounds.
        o_lo, o_hi = 6, 6 + ni
        o_lb, o_ub = 6 + 2 * ni, 6 + 2 * ni + nx
        idx = np.concatenate([
            np.arange(6), o_lo + np.flatnonzero(el),
            o_lb + np.flatnonzero(eb), o_lo + np.flatnonzero(fl),
            o_hi + np.flatnonzero(fu), o_lb + np.flatnonzero(bl),
            o_ub + np.flatnonzero(bu)]).astype(int)
        sign = np.ones(idx.size)
        sign[e[4]:e[5]] = -1.0
        sign[e[6]:e[7]] = -1.0
        meq = 6 + int(counts[1]) + int(counts[2])
        if len(self._layouts) >= self.MAX_LAYOUTS:
            self._layouts.clear()
        lay = (Ct, blocks, idx, sign, np.zeros(idx.size), meq)
        self._layouts[key] = lay
        return lay

    def arrays(self):
        """(R^-1, a, C, b, meq) of quadprog's solve_qp(G=R^-1, a, C, b,
        meq, factorized=True) for the problem's current buffers, or None
        if Q_qdd is not positive definite."""
        p = self.p
        key = (p._lb == p._ub).tobytes()
        lay = self._layouts.get(key)
        if lay is None:
            lay = self._layout(key)
        Ct, blocks, idx, sign, bv, meq = lay
        rows = p._rows
        for cols, r, neg in blocks:
            if neg:
                np.negative(rows[r].T, out=Ct[:, cols])
            else:
                Ct[:, cols] = rows[r].T
        np.multiply(p._bounds[idx], sign, out=bv)
        self._meq = meq
        U, info = self._dpotrf(p._Qv, lower=0, clean=1)
        if info != 0:
            return None
        Ui, info = self._dtrtri(U, lower=0)
        if info != 0:
            return None
        self._Rinv_v[:] = Ui
        if p.cfg.weights.cop_regularization > 0.0:
            # The CoP regularization makes Q_rho two 16 x 16 blocks per
            # tick (still no qdd-rho coupling): factor each.
            nv, n = p.nv, 4 * BASIS
            for k in range(2):
                s = slice(nv + n * k, nv + n * k + n)
                U, info = self._dpotrf(p._Q[s, s], lower=0, clean=1)
                if info != 0:
                    return None
                Ui, info = self._dtrtri(U, lower=0)
                if info != 0:
                    return None
                self._Rinv[s, s] = Ui
        np.negative(p._b, out=self._a)
        return self._Rinv, self._a, Ct, bv, meq

    def solve(self):
        m = self.arrays()
        if m is None:
            return False, None, "matrix G is not positive definite"
        try:
            x = self._solve_qp(*m, factorized=True)[0]
        except ValueError as e:
            return False, None, str(e)
        return True, x, "solved"


class DenseQuadprog:
    """Goldfarb-Idnani (the ``quadprog`` package, the QuadProg++ algorithm
    of Sec. 3.4.5) on the program's matrices.

    quadprog minimises 0.5 x'Hx - a'x subject to C'x >= b with the first
    ``meq`` columns equalities.  Two-sided rows l <= Cx <= u are split into
    Cx >= l and -Cx >= -u, except pinned rows (l == u, e.g. the rho bounds
    of a lifted foot, 0 <= rho <= 0): those become equalities.  Split, a
    pinned row gives two opposite, linearly dependent constraints;
    Goldfarb-Idnani's active-set step needs the active constraints
    linearly independent, and with them quadprog reported "constraints
    are inconsistent" on 75 of the 120 lifted-foot ticks of stand_single's
    first 3 s, although the QP is feasible.  The
    constraint matrix lives in a buffer whose identity (bound) columns
    are rewritten only when the pattern of finite and pinned bounds
    changes.  (The controller solves through :class:`CachedQuadprog`,
    the same layout on its coefficient buffers; this class takes any
    QP's matrices, e.g. those read back from the program.)"""

    def __init__(self):
        self._key = None

    def _layout(self, n, Aeq, l, u, lb, ub):
        el, eb, fl, fu, bl, bu = _layout_masks(l, u, lb, ub)
        key = (n, Aeq.shape[0], el.tobytes(), eb.tobytes(), fl.tobytes(),
               fu.tobytes(), bl.tobytes(), bu.tobytes())
        if key == self._key:
            return
        I = np.eye(n)
        meq = Aeq.shape[0] + int(el.sum()) + int(eb.sum())
        # Column blocks: [Aeq | C pinned | I pinned | C l | -C u | I lb |
        # -I ub]; the first meq are equalities.
        counts = [Aeq.shape[0], el.sum(), eb.sum(), fl.sum(), fu.sum(),
                  bl.sum(), bu.sum()]
        edges = np.concatenate([[0], np.cumsum(counts)]).astype(int)
        self._blk = [slice(edges[i], edges[i + 1]) for i in range(7)]
        self._Ct = np.zeros((n, edges[-1]), order="F")
        self._b = np.zeros(edges[-1])
        self._Ct[:, self._blk[2]] = I[eb].T
        self._Ct[:, self._blk[5]] = I[bl].T
        self._Ct[:, self._blk[6]] = -I[bu].T
        self._masks = (el, eb, fl, fu, bl, bu)
        self._meq = meq
        self._key = key

    def solve(self, H, g, Aeq, beq, C, l, u, lb, ub):
        import quadprog

        self._layout(H.shape[0], Aeq, l, u, lb, ub)
        el, eb, fl, fu, bl, bu = self._masks
        blk, Ct, bv = self._blk, self._Ct, self._b
        Ct[:, blk[0]] = Aeq.T
        Ct[:, blk[1]] = C[el].T
        Ct[:, blk[3]] = C[fl].T
        Ct[:, blk[4]] = -C[fu].T
        bv[blk[0]] = beq
        bv[blk[1]] = l[el]
        bv[blk[2]] = lb[eb]
        bv[blk[3]] = l[fl]
        bv[blk[4]] = -u[fu]
        bv[blk[5]] = lb[bl]
        bv[blk[6]] = -ub[bu]
        try:
            x = quadprog.solve_qp(H, -g, Ct, bv, self._meq)[0]
        except ValueError as e:
            return False, None, str(e)
        return True, x, "solved"


def solve_dense_quadprog(H, g, Aeq, beq, C, l, u, lb, ub):
    """One-off :class:`DenseQuadprog` solve; returns (ok, x, status)."""
    return DenseQuadprog().solve(H, g, Aeq, beq, C, l, u, lb, ub)


# ---------------------------------------------------------------------------
# Task rows (eq. 3.17)
# ---------------------------------------------------------------------------
def momentum_task_rows(terms: DynamicsTerms, hdot_d, weights: WbcWeights):
    """(J, r, w) of the momentum objective: b = hdot_d, J = A (Drake
    [k; l] order; Table 3.1 weights 1 (k_dot) and 10 (l_dot))."""
    w = np.array([weights.angular_momentum] * 3
                 + [weights.linear_momentum] * 3)
    return terms.A, np.asarray(hdot_d, float) - terms.Adot_v, w


def joint_task_rows(cm: ControllerModel, qdd_d, w_joints):
    """(J, r, w) of the joint acceleration objectives (J = selection)."""
    sel = np.zeros((cv.NUM_CONTROLLED, cm.nv))
    sel[np.arange(cv.NUM_CONTROLLED), cm.vi] = 1.0
    keep = np.asarray(w_joints) > 0
    return sel[keep], np.asarray(qdd_d, float)[keep], \
        np.asarray(w_joints, float)[keep]


def contact_task_rows(terms: DynamicsTerms, active, weight):
    """Contact-point accelerations = 0 (Table 3.1: K = B = 0) for the
    active corners: r = 0 - Jdot v."""
    idx = np.repeat(np.asarray(active, bool), 3)
    if not idx.any():
        return None
    return terms.Jc[idx], -terms.Jcdot_v[idx], np.full(idx.sum(), weight)


# ---------------------------------------------------------------------------
# Joint groups
# ---------------------------------------------------------------------------
def joint_task_vectors(cfg: WbcConfig):
    """Per-joint (weight, kp, kd) of the eq. 3.21 objectives (port order):
    arms, waist and head (Table 3.1); the legs have none (0 weight)."""
    w = np.zeros(cv.NUM_CONTROLLED)
    kp = np.zeros(cv.NUM_CONTROLLED)
    kd = np.zeros(cv.NUM_CONTROLLED)
    g, W = cfg.gains, cfg.weights
    for i, name in enumerate(cv.CONTROLLED_JOINTS):
        if name in cv.ARM_JOINTS:
            w[i], kp[i], kd[i] = W.arms, g.arms_kp, g.arms_kd
        elif name in cv.WAIST_JOINTS:
            w[i], kp[i], kd[i] = W.waist, g.waist_kp, g.waist_kd
        elif name in cv.HEAD_JOINTS:
            w[i], kp[i], kd[i] = W.head, g.head_kp, g.head_kd
    return w, kp, kd


def low_level_vectors(ll: LowLevelGains):
    """Per-joint (stiffness, damping) sent to the station."""
    k = np.full(cv.NUM_CONTROLLED, ll.stiffness)
    b = np.zeros(cv.NUM_CONTROLLED)
    for i, name in enumerate(cv.CONTROLLED_JOINTS):
        if "ankle" in name:
            b[i] = ll.ankle_damping
        elif name in cv.LEG_JOINTS:
            b[i] = ll.leg_damping
        elif name in cv.WAIST_JOINTS:
            b[i] = ll.waist_damping
        elif name in cv.HEAD_JOINTS:
            b[i] = ll.head_damping
        elif "wrist" in name:
            b[i] = ll.wrist_damping
        else:
            b[i] = ll.arm_damping
    return k, b


# ---------------------------------------------------------------------------
# The controller tick (pure: state in, result out)
# ---------------------------------------------------------------------------
@dataclass
class TickResult:
    tau: np.ndarray
    qdd: np.ndarray
    f: np.ndarray
    cop: np.ndarray
    integrals: np.ndarray
    status: int
    solve_s: float
    log: np.ndarray
    solution: WbcSolution = None


class WbcCore:
    """One controller tick: task controllers -> QP -> torques.

    Integral states (DCM, pelvis orientation, 2 x swing foot linear and
    angular: 18 entries) are passed in and returned, never kept here.
    """

    N_INTEGRALS = 18

    def __init__(self, cfg: WbcConfig, cm: ControllerModel = None):
        validate_config(cfg)
        self.cfg = cfg
        self.cm = cm or ControllerModel()
        self.cm.corners = contact_corners(cfg.contact_inset_m)
        self.qp = WbcProblem(cfg, self.cm)
        self.dt = 1.0 / cfg.rate_hz
        self.w_j, self.kp_j, self.kd_j = joint_task_vectors(cfg)
        self.rho_max = self.qp.rho_max
        # Constant task Jacobians: joint selection (eq. 3.21 rows) and the
        # pelvis angular rows (the base angular velocity is w_WP, world).
        self._J_joint, _, self._w_joint = joint_task_rows(
            self.cm, np.zeros(cv.NUM_CONTROLLED), self.w_j)
        self._joint_keep = np.asarray(self.w_j) > 0
        self._J_pelvis = np.zeros((3, self.cm.nv))
        self._J_pelvis[:, 0:3] = np.eye(3)
        self._w_pelvis = np.full(3, cfg.weights.pelvis_angular)
        self._setup_fast_path()

    def _setup_fast_path(self):
        """Per-tick constants: gain and weight vectors as arrays, and the
        contact-row selection per support pattern (contiguous slices of
        the corner Jacobian, so the rows are views)."""
        from thor_drake.planning.dcm import (momentum_rate_desired,
                                             vrp_command)

        cfg = self.cfg
        g, W = cfg.gains, cfg.weights
        self._vrp_command = vrp_command
        self._momentum_rate_desired = momentum_rate_desired
        self._dcm_kp = np.asarray(cfg.dcm_kp, float)
        self._dcm_ki = np.asarray(cfg.dcm_ki, float)
        self._w_momentum = np.array([W.angular_momentum] * 3
                                    + [W.linear_momentum] * 3)
        self._pel_gains = [np.asarray(v, float) for v in (
            g.pelvis_kp_angular, g.pelvis_kd_angular, g.pelvis_ki_angular)]
        self._swing_gains = [np.asarray(v, float) for v in (
            g.swing_foot_kp_linear, g.swing_foot_kd_linear,
            g.swing_foot_ki_linear, g.swing_foot_kp_angular,
            g.swing_foot_kd_angular, g.swing_foot_ki_angular)]
        self._w_swing = np.array([W.swing_foot_angular] * 3
                                 + [W.swing_foot_linear] * 3)
        self._zero3 = np.zeros(3)
        self._contact_sel = {}
        self._heel_layouts = {}

    def heel_layout(self, refs):
        """(offsets for ``cm.terms`` or None, (8,) bool mask of the points
        switched off or None) of ``refs.heel_contacts`` (Sec. 3.5.2
        toe-off); (None, None) when both feet use their four corners.
        Built once per layout: the per-foot point arrays are constants."""
        h = getattr(refs, "heel_contacts", None)
        if h is None:
            return None, None
        key = (int(h[0]), int(h[1]))
        lay = self._heel_layouts.get(key)
        if lay is None:
            lay = self._make_heel_layout(key)
            self._heel_layouts[key] = lay
        return lay

    def _make_heel_layout(self, key):
        if key == (tasks.HEEL_ON, tasks.HEEL_ON):
            return None, None
        base = np.asarray(self.cm.corners, float)           # (3, 4)
        pts = np.array([base, base])
        off = np.zeros(NUM_CONTACTS, bool)
        heel, toe = list(HEEL_CORNERS), list(TOE_CORNERS)
        for k, state in enumerate(key):
            if state not in (tasks.HEEL_ON, tasks.HEEL_AT_TOE,
                             tasks.HEEL_OFF):
                raise ValueError(f"heel_contacts[{k}] = {state}")
            if state != tasks.HEEL_ON:
                # Each heel point onto the toe line at its own y: heel
                # right -> toe right, heel left -> toe left.
                pts[k][0, heel] = base[0, toe]
                # The toe line's ends closer to the centre line.
                pts[k][1, :] = np.sign(pts[k][1, :]) * min(
                    self.cfg.toe_line_half_width_m, abs(base[1, 0]))
            if state == tasks.HEEL_OFF:
                off[4 * k + np.array(heel)] = True
        return (self.cm.foot_offsets(pts),
                off if off.any() else None)

    def _contact_rows(self, active_corners):
        """(row indices into the 24 corner rows, their weights, (left,
        right) foot has an active corner) of the active corners (8 bools);
        cached per contact pattern."""
        act = np.asarray(active_corners, bool)
        key = act.tobytes()
        sel = self._contact_sel.get(key)
        if sel is None:
            idx = np.flatnonzero(np.repeat(act, 3))
            feet = (bool(act[0:4].any()), bool(act[4:8].any()))
            if idx.size == 0:
                sel = (None, None, feet)
            elif idx.size == idx[-1] - idx[0] + 1:
                # Contiguous: a slice, so the rows are views.
                sel = (slice(int(idx[0]), int(idx[-1]) + 1),
                       np.full(idx.size, self.cfg.weights.contact_points),
                       feet)
            else:
                sel = (idx, np.full(idx.size,
                                    self.cfg.weights.contact_points), feet)
            self._contact_sel[key] = sel
        return sel

    def contact_upper(self, refs) -> np.ndarray:
        """(8,) per-corner upper bound on each pyramid coefficient (N):
        ``refs.contact_upper`` (fractions per corner) if given, else the
        foot's ``refs.support`` weight for its four corners."""
        cu = getattr(refs, "contact_upper", None)
        # min(max(frac, 0), 1) rho_max, and 0 where not frac > 0 (NaN).
        if cu is None:
            # Per foot, on floats.
            u = [min(f, 1.0) * self.rho_max if f > 0.0 else 0.0
                 for f in np.asarray(refs.support, float).tolist()]
            upper = np.array([u[0]] * 4 + [u[1]] * 4)
        else:
            frac = np.asarray(cu, float)
            upper = np.where(frac > 0.0, np.minimum(frac, 1.0), 0.0) * \
                self.rho_max
        off = self.heel_layout(refs)[1]
        if off is not None:
            upper[off] = 0.0
        return upper

    def task_rows(self, terms: DynamicsTerms, refs, integrals):
        """Builds the eq. 3.17 rows; returns (rows, new integrals, dcm
        log, hdot_d)."""
        cfg, cm, dt = self.cfg, self.cm, self.dt
        I = np.array(integrals, float)
        lim = cfg.gains.integral_limit
        # Momentum: DCM tracking (eqs. 3.19-3.20).
        # The pure eq. 3.19/3.20 functions of planning.dcm, called inline.
        # planning.dcm_systems.DcmTracker holds its outputs in discrete
        # state, so wiring it in front of this system would add one
        # controller tick (6.7 ms) between the CoM estimate and the
        # momentum objective.  TODO: use DcmTracker once it can run as a
        # feedthrough stage (or when the WBC moves to a two-phase tick).
        om, omd = float(refs.omega), float(refs.omega_dot)
        dcm = terms.com + terms.com_dot / om
        I[0:3] = _clip(I[0:3] + dt * (refs.dcm - dcm),
                       cfg.dcm_integral_limit)
        vrp = self._vrp_command(dcm, refs.dcm, refs.dcm_dot, I[0:3], om,
                                omd, self._dcm_kp, self._dcm_ki)
        zlim = cfg.vertical_vrp_limit_m
        if zlim < math.inf:
            z_ref = refs.dcm[2] - refs.dcm_dot[2] / (om - omd / om)
            vrp[2] = min(max(vrp[2], z_ref - zlim), z_ref + zlim)
        hdot_d = self._momentum_rate_desired(terms.com, vrp, om, omd,
                                             cm.mass, terms.h[0:3],
                                             cfg.angular_momentum_damping)
        rows = [(terms.A, hdot_d - terms.Adot_v, self._w_momentum)]
        # Joints (eq. 3.21): arms, waist, head.
        qdd_d = tasks.joint_pd(refs.q, refs.qd, refs.qdd, terms.q, terms.qj,
                               self.kp_j, self.kd_j)
        rows.append((self._J_joint, qdd_d[self._joint_keep],
                     self._w_joint))
        # Pelvis orientation (eq. 3.22, angular only; Sec. 3.7 integral).
        # tasks.orientation_pd(R_r, ...) is cartesian_pd of the rotation
        # error about zero; the error is computed once for both uses.
        e = tasks.rotation_error(refs.pelvis_R, terms.R_pelvis)
        I[3:6] = _clip(I[3:6] + dt * e, lim)
        kp, kd, ki = self._pel_gains
        wd = tasks.cartesian_pd(e, refs.pelvis_w, refs.pelvis_wd,
                                self._zero3, terms.v[0:3], kp, kd, I[3:6],
                                ki)
        rows.append((self._J_pelvis, wd, self._w_pelvis))
        # Feet: contact corners (active) or swing-foot task.
        upper = self.contact_upper(refs)
        sel, w_c, active = self._contact_rows(upper > 0.0)
        if sel is not None:
            # Contact-point accelerations = 0 (Table 3.1: K = B = 0):
            # r = 0 - Jdot v (contact_task_rows).
            rows.append((terms.Jc[sel], -terms.Jcdot_v[sel], w_c))
        kpl, kdl, kil, kpa, kda, kia = self._swing_gains
        hold = getattr(refs, "foot_hold", None)
        feet = range(2)
        if active[0] and active[1] and hold is None:
            I[6:18] = 0.0         # double support, no foot held: no task
            feet = ()
        for k in feet:
            s = slice(6 + 6 * k, 12 + 6 * k)
            if active[k]:
                I[s] = 0.0
                if hold is not None and hold[k]:
                    # A pivoting foot held at its pitch (Sec. 3.5.2): the
                    # swing-foot angular task, PD only, on a foot in
                    # contact.
                    er = tasks.rotation_error(refs.foot_R[k],
                                              terms.X_foot[k][0])
                    a_ang = tasks.cartesian_pd(
                        er, refs.foot_w[k], refs.foot_wd[k], self._zero3,
                        terms.V_foot[k][0:3], kpa, kda)
                    rows.append((terms.J_foot[k][0:3],
                                 a_ang - terms.Jdot_v_foot[k][0:3],
                                 self._w_swing[0:3]))
                continue
            R, p = terms.X_foot[k]
            V = terms.V_foot[k]
            ep = refs.foot_p[k] - p
            er = tasks.rotation_error(refs.foot_R[k], R)
            I[s] = _clip(I[s] + dt * np.concatenate([er, ep]), lim)
            a_lin = tasks.cartesian_pd(
                refs.foot_p[k], refs.foot_v[k], refs.foot_a[k], p, V[3:6],
                kpl, kdl, I[s][3:6], kil)
            a_ang = tasks.cartesian_pd(
                er, refs.foot_w[k], refs.foot_wd[k], self._zero3, V[0:3],
                kpa, kda, I[s][0:3], kia)
            b = np.concatenate([a_ang, a_lin])
            rows.append((terms.J_foot[k], b - terms.Jdot_v_foot[k],
                         self._w_swing))
        log = np.concatenate([refs.dcm, dcm, vrp])
        return rows, I, log, hdot_d, upper

    def tick(self, x, refs, integrals, last_tau) -> TickResult:
        """One control tick at the estimated state ``x`` (controller
        model [q; v]).  Never returns a non-finite torque."""
        cfg = self.cfg

        def fallback(code, solve_s=0.0, integ=integrals, log=None):
            decay = math.exp(-self.dt / cfg.fallback_decay_s)
            tau = np.where(np.isfinite(last_tau), last_tau, 0.0) * decay
            return TickResult(tau, np.zeros(self.cm.nv),
                              np.zeros((NUM_CONTACTS, 3)), np.zeros(2),
                              np.asarray(integ, float), code, solve_s,
                              np.zeros(15) if log is None else log)

        if not np.all(np.isfinite(x)):
            return fallback(STATUS_BAD_STATE)
        terms = self.cm.terms(x, self.heel_layout(refs)[0])
        rows, integ, dlog, hdot_d, upper = self.task_rows(terms, refs,
                                                          integrals)
        # Per corner (4 per foot); WbcProblem.update repeats per basis.
        self.qp.update(terms, rows, upper)
        sol = self.qp.solve()
        log = np.concatenate([dlog, np.zeros(2), terms.com,
                              [refs.omega]])
        if sol.success:
            e = terms.A[3:] @ sol.qdd + terms.Adot_v[3:] - hdot_d[3:]
            miss = math.sqrt(e @ e)
            if miss > cfg.max_momentum_error_ratio * self.cm.mass * GRAVITY:
                r = fallback(STATUS_INADMISSIBLE, sol.solve_s, integrals,
                             log)
                r.solution = sol
                return r
        if not sol.success:
            code = (STATUS_BAD_OUTPUT if sol.status == "non-finite output"
                    else STATUS_SOLVER_FAILED)
            # Integrals are not advanced on a failed tick.
            r = fallback(code, sol.solve_s, integrals, log)
            r.solution = sol
            return r
        fz = sol.f[:, 2]
        total = fz.sum()
        cop = (fz @ terms.p_corners[:, 0:2] / total if total > 1e-6
               else np.zeros(2))
        log[9:11] = cop
        lim = self.cm.effort * max(cfg.torque_limit_scale, 0.0)
        tau = np.minimum(np.maximum(sol.tau, -lim), lim)
        return TickResult(tau, sol.qdd, sol.f, cop, integ, STATUS_OK,
                          sol.solve_s, log, sol)


# ---------------------------------------------------------------------------
# LeafSystem
# ---------------------------------------------------------------------------
from pydrake.common.value import AbstractValue  # noqa: E402
from pydrake.systems.framework import LeafSystem  # noqa: E402

LOG_NAMES = ("dcm_ref_x", "dcm_ref_y", "dcm_ref_z", "dcm_x", "dcm_y",
             "dcm_z", "vrp_x", "vrp_y", "vrp_z", "cop_x", "cop_y", "com_x",
             "com_y", "com_z", "omega")


class WholeBodyController(LeafSystem):
    """The whole-body QP controller at ``rate_hz`` (Sec. 3.4).

    .. pydrake_system::

        name: WholeBodyController
        input_ports:
        - state_estimated   (73, controller model [q; v])
        - task_references   (abstract TaskReferences)
        output_ports:
        - joint_position_desired    (30)
        - joint_velocity_desired    (30)
        - joint_torque_feedforward  (30, eq. 3.18 torques)
        - joint_stiffness           (30)
        - joint_damping             (30)
        - qdd_optimized             (36)
        - contact_forces_optimized  (24, 8 corners x world force)
        - cop_optimized             (2, world xy)
        - solve_status  (4: [status code, solve ms, failures, ticks])
        - wbc_log       (15: LOG_NAMES)

    Every output is discrete state (held between ticks), so nothing feeds
    through: the estimator can read ``qdd_optimized`` without a loop.
    """

    def __init__(self, *, config: WbcConfig, controller_model=None,
                 q_initial=None):
        super().__init__()
        from thor_drake.control.tasks import TaskReferences

        self.core = WbcCore(config, controller_model)
        cm = self.core.cm
        n = cv.NUM_CONTROLLED
        self._x_in = self.DeclareVectorInputPort("state_estimated",
                                                 cm.nq + cm.nv)
        self._ref_in = self.DeclareAbstractInputPort(
            "task_references", AbstractValue.Make(_dummy_refs(
                TaskReferences)))
        q0 = np.zeros(n) if q_initial is None else np.asarray(q_initial)
        self._qd = self.DeclareDiscreteState(q0)
        self._vd = self.DeclareDiscreteState(n)
        self._tau = self.DeclareDiscreteState(n)
        self._qdd = self.DeclareDiscreteState(cm.nv)
        self._f = self.DeclareDiscreteState(3 * NUM_CONTACTS)
        self._cop = self.DeclareDiscreteState(2)
        self._int = self.DeclareDiscreteState(WbcCore.N_INTEGRALS)
        self._status = self.DeclareDiscreteState(4)
        self._log = self.DeclareDiscreteState(len(LOG_NAMES))
        k, b = low_level_vectors(config.low_level)
        self._k, self._b = k, b
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / config.rate_hz, 0.0,
                                                self._update)
        self.DeclareStateOutputPort("joint_position_desired", self._qd)
        self.DeclareStateOutputPort("joint_velocity_desired", self._vd)
        self.DeclareStateOutputPort("joint_torque_feedforward", self._tau)
        self.DeclareVectorOutputPort(
            "joint_stiffness", n, lambda c, o: o.SetFromVector(self._k),
            prerequisites_of_calc={self.nothing_ticket()})
        self.DeclareVectorOutputPort(
            "joint_damping", n, lambda c, o: o.SetFromVector(self._b),
            prerequisites_of_calc={self.nothing_ticket()})
        self.DeclareStateOutputPort("qdd_optimized", self._qdd)
        self.DeclareStateOutputPort("contact_forces_optimized", self._f)
        self.DeclareStateOutputPort("cop_optimized", self._cop)
        self.DeclareStateOutputPort("solve_status", self._status)
        self.DeclareStateOutputPort("wbc_log", self._log)

    def _update(self, context, ds):
        core = self.core
        cm = core.cm
        x = self._x_in.Eval(context)
        refs = self._ref_in.Eval(context)
        integ = context.get_discrete_state(self._int).get_value()
        last = context.get_discrete_state(self._tau).get_value()
        status = context.get_discrete_state(self._status).get_value().copy()
        r = core.tick(x, refs, integ, last)
        status[0] = r.status
        status[1] = 1e3 * r.solve_s
        if r.status != STATUS_OK:
            status[2] += 1
        status[3] += 1
        ds.set_value(self._tau, r.tau)
        ds.set_value(self._qdd, r.qdd)
        ds.set_value(self._f, r.f.reshape(-1))
        ds.set_value(self._cop, r.cop)
        ds.set_value(self._int, r.integrals)
        ds.set_value(self._status, status)
        ds.set_value(self._log, r.log)
        if r.status == STATUS_OK:
            ds.set_value(self._qd, x[cm.qi])
            ds.set_value(self._vd, x[cm.nq:][cm.vi]
                         + 0.5 * core.dt * r.qdd[cm.vi])
        else:
            # Fallback: hold the last setpoints' positions, zero velocity:
            # the station's damping brings the joints to rest.
            ds.set_value(self._vd, np.zeros(cv.NUM_CONTROLLED))


def _dummy_refs(cls):
    z3 = np.zeros(3)
    return cls(support=np.ones(2), dcm=z3, dcm_dot=z3, omega=3.5,
               omega_dot=0.0, foot_p=np.zeros((2, 3)),
               foot_v=np.zeros((2, 3)), foot_a=np.zeros((2, 3)),
               foot_R=np.array([np.eye(3)] * 2),
               foot_w=np.zeros((2, 3)), foot_wd=np.zeros((2, 3)),
               pelvis_R=np.eye(3), pelvis_w=z3, pelvis_wd=z3,
               q=np.zeros(cv.NUM_CONTROLLED),
               qd=np.zeros(cv.NUM_CONTROLLED),
               qdd=np.zeros(cv.NUM_CONTROLLED))
