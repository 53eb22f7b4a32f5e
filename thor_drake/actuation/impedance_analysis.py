"""Linear analysis of the cascaded joint impedance loop (Sec. 2.4.3).

The motor-controller diagram (SeaBank + SeaForceController +
JointImpedanceController + JointStateEstimator) closed around a *rigid
load*: the 12 leg joints as one constant inertia M(q0) (the fixed-base leg
at its nominal hanging posture, from Drake's CalcMassMatrix), optionally
with the gravity stiffness dtau_g/dq at q0.  Every system runs at the
force-loop rate, all are AutoDiff-capable, and the nonsmooth features
(friction, saturation, quantization, noise) are switched off, so Drake's
``Linearize`` returns the exact discrete closed loop.

:func:`closed_loop_eigenvalues` gives its spectrum; :func:`max_stable_
stiffness` bisects the highest stable stiffness of one joint at given
damping, the point of Sec. 2.4.3: the outer (impedance) loop's stability
depends on the inner (force) loop's bandwidth.
"""

from dataclasses import replace

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import BasicVector_, DiagramBuilder_, \
    LeafSystem_
from pydrake.systems.primitives import ConstantVectorSource_
from pydrake.systems.scalar_conversion import TemplateSystem

from thor_drake import conventions as cv
from thor_drake.actuation.joint_space import (
    SETPOINTS, JointEstimatorConfig, JointImpedanceConfig,
    JointImpedanceController_, JointStateEstimator_)
from thor_drake.actuation.mechanisms import make_leg_actuation
from thor_drake.actuation.sea_chain import wire_motor_controller
from thor_drake.actuation.sea import (
    SeaBank_, SeaConfig, SeaForceController_, SeaForceControllerConfig)

N = len(cv.LEG_JOINTS)


@TemplateSystem.define("RigidLoad_", T_list=(float, AutoDiffXd))
def RigidLoad_(T):

    class Impl(LeafSystem_[T]):
        """M qddot = tau + tau_ext - D qdot - tau_hold - G (q - q0): a linear
        joint-space load (tau_hold: the torque that holds it still at q0,
        G its gradient: gravity to first order), discrete (symplectic Euler) at ``rate_hz``.
        Inputs ``joint_torque`` (actuators), ``external_torque``; output
        ``joint_state`` [q; v] (state)."""

        def _construct(self, M=None, D=None, G=None, q0=None, tau_hold=None,
                       rate_hz=2000.0, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._M, self._D, self._G = (np.asarray(x, float)
                                         for x in (M, D, G))
            self._hold = np.zeros(self._M.shape[0]) if tau_hold is None \
                else np.asarray(tau_hold, float)
            self._q0 = np.asarray(q0, float)
            self._Minv = np.linalg.inv(self._M)
            self._dt = 1.0 / rate_hz
            self._rate = rate_hz
            n = self._M.shape[0]
            self._n = n
            self._tau = self.DeclareVectorInputPort("joint_torque", n)
            self._ext = self.DeclareVectorInputPort("external_torque", n)
            self._x = self.DeclareDiscreteState(BasicVector_[T](
                np.concatenate([self._q0, np.zeros(n)]).tolist()))
            self.DeclarePeriodicDiscreteUpdateEvent(self._dt, 0.0,
                                                    self._update)
            self.DeclareStateOutputPort("joint_state", self._x)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._M, other._D, other._G, other._q0,
                            other._hold, other._rate, converter=converter)

        def _update(self, context, ds):
            x = context.get_discrete_state(self._x).CopyToVector()
            n = self._n
            q, v = x[:n], x[n:]
            tau = np.asarray(self._tau.Eval(context)) + np.asarray(
                self._ext.Eval(context))
            a = self._Minv @ (tau - self._hold - self._D @ v -
                              self._G @ (q - self._q0))
            v_new = v + self._dt * a
            ds.set_value(self._x, np.concatenate([q + self._dt * v_new,
                                                  v_new]))

    return Impl


def leg_load(q0=None, *, gravity: bool = True):
    """(M, G) of the fixed-base legs at ``q0`` (default: hanging posture).

    G = -d tau_g / dq (the gravity stiffness), by central differences.
    """
    from thor_drake.actuation.leg_stand import HANG_POSTURE, InverseDynamics

    q0 = HANG_POSTURE if q0 is None else np.asarray(q0, float)
    inv = InverseDynamics()
    inv.plant.SetPositions(inv.context, q0)
    M = inv.plant.CalcMassMatrix(inv.context)
    G = np.zeros((N, N))
    if gravity:
        eps = 1e-6
        for j in range(N):
            dq = np.zeros(N)
            dq[j] = eps
            # inverse dynamics at rest = -tau_g: its derivative is G.
            G[:, j] = (inv.gravity(q0 + dq) - inv.gravity(q0 - dq)) / (
                2 * eps)
    return M, G, q0


def linear_sea_config(sea: SeaConfig = None) -> SeaConfig:
    """The SEA plant without friction, saturation, quantization, noise."""
    sea = SeaConfig() if sea is None else sea
    return replace(sea, friction_enabled=False, saturation_enabled=False,
                   quantization_enabled=False, noise_enabled=False)


def build_impedance_loop(*, stiffness, damping, q0=None,
                         impedance: JointImpedanceConfig = None,
                         force_controller: SeaForceControllerConfig = None,
                         estimator: JointEstimatorConfig = None,
                         sea: SeaConfig = None, gravity: bool = True,
                         joint_damping=0.0, velocity: str = "sea"):
    """The linearizable closed loop around the rigid leg load.

    Returns (diagram, handles dict).  Setpoints: hold q0 with the given
    per-joint ``stiffness`` and ``damping`` (12,), zero feedforward other
    than the static gravity torque at q0.
    """
    from thor_drake.actuation.leg_stand import InverseDynamics

    impedance = impedance or JointImpedanceConfig()
    force_controller = force_controller or SeaForceControllerConfig(
        rate_hz=impedance.rate_hz)
    estimator = estimator or JointEstimatorConfig(rate_hz=impedance.rate_hz)
    sea = linear_sea_config(sea or SeaConfig(rate_hz=impedance.rate_hz))
    M, G, q0 = leg_load(q0, gravity=gravity)
    tau_g = InverseDynamics().gravity(q0) if gravity else np.zeros(N)
    geometry = make_leg_actuation()
    b = DiagramBuilder_[float]()
    load = b.AddSystem(RigidLoad_[float](
        M=M, D=np.eye(N) * joint_damping, G=G, q0=q0, tau_hold=tau_g,
        rate_hz=impedance.rate_hz))
    bank = b.AddSystem(SeaBank_[float](sea, geometry))
    fc = b.AddSystem(SeaForceController_[float](force_controller))
    imp = b.AddSystem(JointImpedanceController_[float](impedance, geometry))
    est = b.AddSystem(JointStateEstimator_[float](estimator, geometry))
    b.Connect(load.get_output_port(), bank.GetInputPort("joint_state"))
    b.Connect(bank.GetOutputPort("joint_torque"),
              load.GetInputPort("joint_torque"))
    # Joint position: the load's q (no quantization in the linear model).
    from pydrake.systems.primitives import MatrixGain_

    pick_q = b.AddSystem(MatrixGain_[float](np.hstack([np.eye(N),
                                                       np.zeros((N, N))])))
    b.Connect(load.get_output_port(), pick_q.get_input_port())
    wire_motor_controller(b, bank=bank, force_controller=fc, impedance=imp,
                          estimator=est,
                          joint_position_port=pick_q.get_output_port(),
                          velocity=velocity)
    values = {"joint_position_desired": q0, "joint_velocity_desired": 0 * q0,
              "joint_torque_feedforward": tau_g,
              "joint_stiffness": np.asarray(stiffness, float),
              "joint_damping": np.asarray(damping, float)}
    for name in SETPOINTS:
        src = b.AddSystem(ConstantVectorSource_[float](values[name]))
        b.Connect(src.get_output_port(), imp.GetInputPort(name))
    b.ExportInput(load.GetInputPort("external_torque"), "external_torque")
    b.ExportOutput(load.get_output_port(), "joint_state")
    diagram = b.Build()
    handles = dict(load=load, bank=bank, force_controller=fc, impedance=imp,
                   estimator=est, q0=q0, tau_g=tau_g, geometry=geometry)
    return diagram, handles


def equilibrium_context(diagram, h):
    """The closed loop's equilibrium: at rest at q0, the springs carrying
    the static gravity load, every filter at steady state, no external
    torque."""
    ctx = diagram.CreateDefaultContext()
    diagram.get_input_port(0).FixValue(ctx, np.zeros(N))
    q0, tau_g = h["q0"], h["tau_g"]
    f0 = h["geometry"].forces_from_torques(q0, tau_g)
    h["bank"].set_initial_state(h["bank"].GetMyContextFromRoot(ctx), q0, f0)
    fc = h["force_controller"]
    fc.set_initial_state(fc.GetMyContextFromRoot(ctx), f0)
    imp = h["impedance"]
    ictx = imp.GetMyContextFromRoot(ctx)
    ictx.SetDiscreteState(imp.EvalUniquePeriodicDiscreteUpdate(ictx))
    # Estimator: run its update once so C, the last inputs and the init
    # flag are consistent with the equilibrium.
    est = h["estimator"]
    ectx = est.GetMyContextFromRoot(ctx)
    for _ in range(2):
        ectx.SetDiscreteState(est.EvalUniquePeriodicDiscreteUpdate(ectx))
    return ctx


def linearize_loop(diagram, h):
    """The discrete closed loop from ``external_torque`` to ``joint_state``
    (a thor_drake.analysis.frequency.LinearModel): the joint impedance."""
    from thor_drake.analysis.frequency import linearize

    ctx = equilibrium_context(diagram, h)
    return linearize(diagram, ctx, "external_torque", "joint_state",
                     equilibrium_check_tolerance=1e-6)


def without_bookkeeping(model):
    """The LinearModel without pure bookkeeping states (counters, offsets,
    flags: identity rows and columns, eigenvalue exactly 1, decoupled from
    everything else), which would make I - A singular."""
    from thor_drake.analysis.frequency import LinearModel

    A = model.A
    n = A.shape[0]
    keep = []
    for i in range(n):
        e = np.zeros(n)
        e[i] = 1.0
        bookkeeping = np.allclose(A[:, i], e, atol=1e-12) and \
            np.allclose(A[i, :], e, atol=1e-12) and \
            np.allclose(model.B[i], 0.0) and np.allclose(model.C[:, i], 0.0)
        if not bookkeeping:
            keep.append(i)
    return LinearModel(A[np.ix_(keep, keep)], model.B[keep],
                       model.C[:, keep], model.D, model.time_period)


def closed_loop_eigenvalues(diagram, h) -> np.ndarray:
    """Eigenvalues of the discrete closed loop (bookkeeping modes removed)."""
    return np.linalg.eigvals(without_bookkeeping(
        linearize_loop(diagram, h)).A)


def spectral_radius(**kwargs) -> float:
    diagram, h = build_impedance_loop(**kwargs)
    return float(np.max(np.abs(closed_loop_eigenvalues(diagram, h))))


def max_stable_stiffness(joint: str, *, damping: float, base_stiffness,
                         base_damping, lo=0.0, hi=1e5, tol=0.01,
                         **kwargs) -> float:
    """Highest stiffness of ``joint`` with the closed loop stable (spectral
    radius < 1), by bisection between ``lo`` (stable) and ``hi``; the other
    joints keep ``base_stiffness``/``base_damping``."""
    i = cv.LEG_JOINTS.index(joint)

    def radius(k):
        stiff = np.array(base_stiffness, float).copy()
        damp = np.array(base_damping, float).copy()
        stiff[i], damp[i] = k, damping
        return spectral_radius(stiffness=stiff, damping=damp, **kwargs)

    if radius(lo) >= 1.0:
        raise ValueError(f"the loop is unstable already at K = {lo}")
    if radius(hi) < 1.0:
        return hi
    while hi - lo > tol * max(lo, 1.0):
        mid = 0.5 * (lo + hi)
        if radius(mid) < 1.0:
            lo = mid
        else:
            hi = mid
    return lo
