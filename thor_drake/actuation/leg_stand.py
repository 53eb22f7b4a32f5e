"""The Chapter 2 test stand: THOR's legs on a fixed torso, through the SEAs.

``build_leg_stand`` wires the fixed-base plant (``model.add_thor(...,
"fixed_leg")``: pelvis welded, both legs free, 12 joints) to the same
motor-controller chain as the station's ``actuation: !SeaActuation`` (bus,
joint impedance, force loop, SEAs, joint state estimation), with a
reference generator on the high-level side.  The experiments of Sec. 2.5
(:mod:`thor_drake.actuation.leg_experiments`) run on it.

References are :class:`LegReference` systems at the bus rate: a joint
trajectory (q_d, qdot_d, qddot_d as functions of time) plus feedforward
torques from Drake's inverse dynamics on a *controller model* whose leg
masses may differ from the simulated ones (``model_mass_scale``), and
per-joint stiffness and damping.
"""

from dataclasses import dataclass
from typing import Callable

import numpy as np
from pydrake.multibody.plant import (
    AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig)
from pydrake.multibody.tree import MultibodyForces, SpatialInertia
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from thor_drake import conventions as cv
from thor_drake import model
from thor_drake.actuation.bus import CanBus
from thor_drake.actuation.sea_chain import (
    SeaActuation, add_sea_leg_chain, initialize_sea_leg_chain)
from thor_drake.errors import ThorInputError

N = len(cv.LEG_JOINTS)
#: A hanging-leg posture inside every joint range (knees slightly bent).
HANG_POSTURE = np.array([0.0, 0.0, -0.1, 0.2, -0.1, 0.0] * 2)


def make_controller_model(mass_scale: float = 1.0):
    """The fixed-base leg model used for inverse dynamics, every leg body's
    mass (and inertia) scaled by ``mass_scale`` (a model error)."""
    plant = MultibodyPlant(0.0)
    model.add_thor(plant, "fixed_leg")
    plant.Finalize()
    context = plant.CreateDefaultContext()
    if mass_scale != 1.0:
        for side in "lr":
            for name in ("hip_yaw_link", "hip_roll_link", "thigh", "shank",
                         "ankle_pitch_link", "ankle_roll_link", "sole"):
                body = plant.GetBodyByName(f"{side}_{name}")
                M = body.CalcSpatialInertiaInBodyFrame(context)
                # Same shape (unit inertia and CoM), scaled mass.
                body.SetSpatialInertiaInBodyFrame(context, SpatialInertia(
                    M.get_mass() * mass_scale, M.get_com(),
                    M.get_unit_inertia()))
    return plant, context


class InverseDynamics:
    """tau = M(q) qddot + C(q, qdot) qdot - tau_g(q) on a leg model."""

    def __init__(self, mass_scale: float = 1.0):
        self.plant, self.context = make_controller_model(mass_scale)
        self.forces = MultibodyForces(self.plant)

    def __call__(self, q, v, vdot):
        self.plant.SetPositions(self.context, q)
        self.plant.SetVelocities(self.context, v)
        self.forces.SetZero()
        self.plant.CalcForceElementsContribution(self.context, self.forces)
        return self.plant.CalcInverseDynamics(self.context, vdot,
                                              self.forces)

    def gravity(self, q):
        return self(q, np.zeros(N), np.zeros(N))


@dataclass
class LegReferenceSpec:
    """What the high-level side commands on the stand.

    Attributes:
        trajectory: t -> (q_d, qdot_d, qddot_d), each (12,).
        stiffness, damping: per-joint K, B (12,).
        feedforward: "inverse_dynamics" (along the trajectory, on the
            controller model), "gravity" (gravity only, at the measured
            position) or "none".
        model_mass_scale: controller-model leg mass / simulated.
    """
    trajectory: Callable
    stiffness: np.ndarray
    damping: np.ndarray
    feedforward: str = "inverse_dynamics"
    model_mass_scale: float = 1.0


class LegReference(LeafSystem):
    """Setpoint generator on the high-level computer, at the bus rate.

    Outputs the five setpoint vectors (12 each) plus ``joint_acceleration
    _desired``; input ``joint_position_measured`` (used by the gravity
    feedforward).
    """

    def __init__(self, spec: LegReferenceSpec, period: float):
        super().__init__()
        if spec.feedforward not in ("inverse_dynamics", "gravity", "none"):
            raise ThorInputError(
                f"feedforward must be 'inverse_dynamics', 'gravity' or "
                f"'none', got {spec.feedforward!r}")
        self._spec = spec
        self._id = InverseDynamics(spec.model_mass_scale)
        self._q_meas = self.DeclareVectorInputPort("joint_position_measured",
                                                   N)
        self._state = self.DeclareDiscreteState(4 * N)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        for k, name in enumerate(("joint_position_desired",
                                  "joint_velocity_desired",
                                  "joint_acceleration_desired",
                                  "joint_torque_feedforward")):
            self.DeclareVectorOutputPort(
                name, N, self._make_calc(k),
                prerequisites_of_calc={self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "joint_stiffness", N,
            lambda c, o: o.SetFromVector(spec.stiffness))
        self.DeclareVectorOutputPort(
            "joint_damping", N, lambda c, o: o.SetFromVector(spec.damping))

    def _make_calc(self, k):
        def calc(context, output):
            x = context.get_discrete_state(self._state).get_value()
            output.SetFromVector(x[k * N:(k + 1) * N])
        return calc

    def values_at(self, t, q_measured):
        q, v, a = (np.asarray(x, float) for x in self._spec.trajectory(t))
        mode = self._spec.feedforward
        if mode == "inverse_dynamics":
            ff = self._id(q, v, a)
        elif mode == "gravity":
            ff = self._id.gravity(q_measured)
        else:
            ff = np.zeros(N)
        return np.concatenate([q, v, a, ff])

    def _update(self, context, ds):
        ds.set_value(self._state, self.values_at(
            context.get_time(), self._q_meas.Eval(context)))


class ExternalTorque(LeafSystem):
    """A generalized force on the plant: t -> tau_ext (12,)."""

    def __init__(self, function: Callable):
        super().__init__()
        self.DeclareVectorOutputPort(
            "generalized_force", N,
            lambda c, o: o.SetFromVector(function(c.get_time())))


@dataclass
class LegStand:
    """The built stand and its handles."""
    diagram: object
    plant: object
    chain: object
    reference: LegReference
    loggers: dict
    spec: LegReferenceSpec

    def initialize(self, root_context, q0=None):
        """Legs at ``q0`` at rest, springs at the static load."""
        q0 = HANG_POSTURE if q0 is None else np.asarray(q0)
        pctx = self.plant.GetMyMutableContextFromRoot(root_context)
        self.plant.SetPositions(pctx, q0)
        self.plant.SetVelocities(pctx, np.zeros(N))
        initialize_sea_leg_chain(self.chain, root_context, q0,
                                 stiffness=self.spec.stiffness,
                                 damping=self.spec.damping)
        ref_ctx = self.reference.GetMyMutableContextFromRoot(root_context)
        ref_ctx.SetDiscreteState(0, self.reference.values_at(0.0, q0))


def build_leg_stand(spec: LegReferenceSpec, *,
                    actuation: SeaActuation = None,
                    external_torque: Callable = None,
                    log_period: float = 1.0 / 400.0,
                    time_step: float = 5e-4) -> LegStand:
    """Builds the fixed-base leg stand.

    Args:
        spec: the commanded reference.
        actuation: the SEA chain config (defaults: Tables 2.2/2.3, friction,
            noise and quantization on, eq. 2.20 damping).
        external_torque: optional t -> (12,) generalized force on the legs
            (the "manual" rotation of Fig. 2.15).
        log_period: logging period (s) of the loggers (400 Hz, as the
            dissertation's sysid sampling).
        time_step: plant step (s).  0.5 ms: the force-loop period, so the
            joint angles the motor controllers sample change every tick (at
            1 ms they step every other tick, and every differentiated
            sensor shows a 1 kHz ripple that is an artefact of the
            simulation, not of the estimator).
    """
    actuation = SeaActuation() if actuation is None else actuation
    b = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=time_step, use_sampled_output_ports=False), b)
    robot = model.add_thor(plant, "fixed_leg")
    model.filter_self_collisions(plant, scene_graph, robot)
    plant.Finalize()
    if plant.num_velocities() != N:
        raise AssertionError("the leg stand needs the 12-joint model")
    chain = add_sea_leg_chain(b, config=actuation,
                              leg_state_port=plant.get_state_output_port())
    ref = b.AddSystem(LegReference(spec, 1.0 / actuation.bus.rate_hz))
    ref.set_name("leg_reference")
    b.Connect(chain.encoders.GetOutputPort("joint_position_measured"),
              ref.GetInputPort("joint_position_measured"))
    names = ("joint_position_desired", "joint_velocity_desired",
             "joint_torque_feedforward", "joint_stiffness", "joint_damping")
    bus = b.AddSystem(CanBus(
        signals=[(n, N, 0.0) for n in names], config=actuation.bus))
    bus.set_name("can_bus")
    b.Connect(b.AddSystem(ConstantVectorSource([1.0])).get_output_port(),
              bus.GetInputPort("uniform_sample"))
    for n in names:
        b.Connect(ref.GetOutputPort(n), bus.GetInputPort(n))
        b.Connect(bus.GetOutputPort(n), chain.impedance.GetInputPort(n))
    b.Connect(chain.bank.GetOutputPort("joint_torque"),
              plant.get_actuation_input_port())
    if external_torque is not None:
        ext = b.AddSystem(ExternalTorque(external_torque))
        b.Connect(ext.get_output_port(),
                  plant.get_applied_generalized_force_input_port())
    loggers = {
        "state": LogVectorOutput(plant.get_state_output_port(), b,
                                 log_period),
        "reference": LogVectorOutput(
            ref.GetOutputPort("joint_position_desired"), b, log_period),
        "velocity_reference": LogVectorOutput(
            ref.GetOutputPort("joint_velocity_desired"), b, log_period),
        "feedforward": LogVectorOutput(
            ref.GetOutputPort("joint_torque_feedforward"), b, log_period),
        "torque_measured": LogVectorOutput(
            chain.estimator.GetOutputPort("joint_torque_estimated"), b,
            log_period),
        "velocity_sea": LogVectorOutput(
            chain.estimator.GetOutputPort("joint_velocity_estimated"), b,
            log_period),
        "velocity_encoder": LogVectorOutput(
            chain.estimator.GetOutputPort("joint_velocity_encoder"), b,
            log_period),
        "torque_true": LogVectorOutput(
            chain.bank.GetOutputPort("joint_torque"), b, log_period),
    }
    diagram = b.Build()
    diagram.set_name("leg_stand")
    return LegStand(diagram=diagram, plant=plant, chain=chain,
                    reference=ref, loggers=loggers, spec=spec)


def simulate_leg_stand(stand: LegStand, duration: float, *, seed: int = 0,
                       q0=None):
    """Runs the stand; returns {name: (t, data)} of every logger."""
    from pydrake.common import RandomGenerator
    from pydrake.systems.analysis import Simulator

    sim = Simulator(stand.diagram)
    ctx = sim.get_mutable_context()
    stand.diagram.SetRandomContext(ctx, RandomGenerator(seed))
    stand.initialize(ctx, q0)
    sim.Initialize()
    sim.AdvanceTo(duration)
    out = {}
    for name, logger in stand.loggers.items():
        log = logger.FindLog(ctx)
        out[name] = (log.sample_times(), log.data())
    return out

