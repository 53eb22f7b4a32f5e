"""``actuation: !SeaActuation``: the motor-controller side of the station.

The chain for the 12 leg joints, all at the force-loop rate (2 kHz):

    bus setpoints --> JointImpedanceController --f_d--> SeaForceController
                          ^ q (abs. encoders)             | i_M
                          ^ qdot, ldot (JointStateEstimator) v
                          |                              SeaBank --tau--> plant
                          +---- load cell f, motor angle ---+

The upper body (waist, arms, head) uses stiff rotary servos with high-gain
velocity control (Sec. 3.6.1), modelled by the plant's own PD-controlled
actuators (integrated implicitly by SAP, so stiff gains are stable), with
the bus's position and velocity setpoints as the PD targets and the torque
setpoints as feedforward.  In this mode the ``joint_stiffness`` and
``joint_damping`` inputs act on the leg joints only; the servo gains are
configuration.

:func:`add_sea_leg_chain` builds the leg chain around any plant whose 12
leg joints are given (the full robot in the station, or the fixed-base leg
stand of Ch. 2 in :mod:`thor_drake.actuation.leg_stand`).
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.primitives import MatrixGain

from thor_drake import conventions as cv
from thor_drake.actuation.bus import CanBusConfig, validate_bus
from thor_drake.actuation.joint_space import (
    AbsoluteJointEncoders, JointEstimatorConfig, JointImpedanceConfig,
    JointImpedanceController, JointStateEstimator)
from thor_drake.actuation.mechanisms import make_leg_actuation
from thor_drake.actuation.sea import (
    SeaBank, SeaConfig, SeaForceController, SeaForceControllerConfig)
from thor_drake.errors import ThorInputError

N = len(cv.LEG_JOINTS)


@dataclass
class SeaActuation:
    """Series elastic leg actuators with the cascaded joint controller.

    Attributes:
        sea: the SEA plant (Tables 2.2, 2.3; friction, sensors).  In a
            scenario, the load-cell noise is seeded by the scenario's
            ``random_seed`` (``sea.seed`` is then ignored).
        force_controller: the force loop (eqs. 2.17-2.19).
        impedance: joint impedance on the motor controllers (eqs. 2.20,
            3.25, 3.26).
        estimator: joint state estimation (eqs. 2.11-2.14).
        bus: the 500 Hz setpoint bus (Sec. 2.3.2).
        encoder_bits: absolute joint encoder resolution (15, Sec. 2.3.4).
        velocity_estimate: leg joint velocity reported to the high-level
            computer: "sea" (eq. 2.14, load cell + motor encoder) or
            "encoder" (absolute encoder derivative, Sec. 3.6.2).
        servo_stiffness: upper-body servo position gain (N m/rad;
            assumption: stiff industrial servos).
        servo_damping: upper-body servo velocity gain (N m s/rad).
    """
    sea: SeaConfig = field(default_factory=SeaConfig)
    force_controller: SeaForceControllerConfig = field(
        default_factory=SeaForceControllerConfig)
    impedance: JointImpedanceConfig = field(
        default_factory=JointImpedanceConfig)
    estimator: JointEstimatorConfig = field(
        default_factory=JointEstimatorConfig)
    bus: CanBusConfig = field(default_factory=CanBusConfig)
    encoder_bits: int = 15
    velocity_estimate: str = "sea"
    servo_stiffness: float = 1000.0
    servo_damping: float = 20.0

    @property
    def bus_rate_hz(self) -> float:
        return self.bus.rate_hz

    def validate(self) -> None:
        self.sea.validate()
        self.force_controller.validate()
        self.impedance.validate()
        self.estimator.validate()
        validate_bus(self.bus)
        rates = {"sea.rate_hz": self.sea.rate_hz,
                 "force_controller.rate_hz": self.force_controller.rate_hz,
                 "impedance.rate_hz": self.impedance.rate_hz,
                 "estimator.rate_hz": self.estimator.rate_hz}
        if len(set(rates.values())) != 1:
            raise ThorInputError(
                "actuation: the motor-controller rates must be equal (one "
                f"rate keeps the loop linearizable), got {rates}")
        if self.sea.num_actuators != N or \
                self.force_controller.num_actuators != N:
            raise ThorInputError("actuation: the leg chain has 12 SEAs")
        if self.velocity_estimate not in ("sea", "encoder"):
            raise ThorInputError(
                "actuation.velocity_estimate must be 'sea' or 'encoder', got "
                f"{self.velocity_estimate!r}")
        for name in ("servo_stiffness", "servo_damping"):
            if not getattr(self, name) >= 0:
                raise ThorInputError(f"actuation.{name} must be >= 0")
        if not 2 <= self.encoder_bits <= 32:
            raise ThorInputError("actuation.encoder_bits must be in [2, 32]")


@dataclass
class SeaLegChain:
    """Handles of the leg chain's systems."""
    bank: object
    force_controller: object
    impedance: object
    estimator: object
    encoders: object


def selector(rows, num_columns) -> np.ndarray:
    """Matrix picking ``rows`` (indices) out of a vector of num_columns."""
    S = np.zeros((len(rows), num_columns))
    S[np.arange(len(rows)), rows] = 1.0
    return S


def add_sea_leg_chain(builder, *, config: SeaActuation, leg_state_port,
                      name_prefix: str = "") -> SeaLegChain:
    """Adds the 12-SEA chain; connects the leg joint state to it.

    Args:
        builder: the DiagramBuilder.
        config: the SeaActuation config (validated here).
        leg_state_port: an output port carrying [q_leg (12); v_leg (12)] in
            LEG_JOINTS order.
    Returns:
        SeaLegChain.  Still unconnected: the impedance controller's five
        setpoint inputs.  Outputs of interest: ``bank.joint_torque`` (to the
        plant), ``estimator.joint_velocity_estimated`` and
        ``estimator.joint_torque_estimated``.
    """
    config.validate()
    geometry = make_leg_actuation()
    b = builder
    bank = b.AddSystem(SeaBank(config.sea, geometry))
    bank.set_name(name_prefix + "sea_bank")
    fc = b.AddSystem(SeaForceController(config.force_controller))
    fc.set_name(name_prefix + "sea_force_controller")
    imp = b.AddSystem(JointImpedanceController(config.impedance, geometry))
    imp.set_name(name_prefix + "joint_impedance")
    est = b.AddSystem(JointStateEstimator(config.estimator, geometry))
    est.set_name(name_prefix + "joint_state_estimator")
    enc = b.AddSystem(AbsoluteJointEncoders(
        bits=config.encoder_bits, rate_hz=config.estimator.rate_hz))
    enc.set_name(name_prefix + "joint_encoders")
    b.Connect(leg_state_port, bank.GetInputPort("joint_state"))
    b.Connect(leg_state_port, enc.GetInputPort("joint_state"))
    wire_motor_controller(
        b, bank=bank, force_controller=fc, impedance=imp, estimator=est,
        joint_position_port=enc.GetOutputPort("joint_position_measured"),
        velocity=config.velocity_estimate)
    return SeaLegChain(bank=bank, force_controller=fc, impedance=imp,
                       estimator=est, encoders=enc)


def wire_motor_controller(b, *, bank, force_controller, impedance,
                          estimator, joint_position_port, velocity="sea"):
    """The motor controller's internal connections (Fig. 2.4 / 2.7):
    sensors -> joint state estimator -> joint impedance -> force loop ->
    motor current.  ``joint_position_port`` carries the joint positions
    (the absolute encoders); ``velocity`` picks the impedance controller's
    joint velocity: "sea" (eq. 2.14) or "encoder"."""
    if velocity not in ("sea", "encoder"):
        raise ThorInputError(f"velocity must be 'sea' or 'encoder', got "
                             f"{velocity!r}")
    est, imp, fc = estimator, impedance, force_controller
    b.Connect(bank.GetOutputPort("load_cell_force"),
              est.GetInputPort("load_cell_force"))
    b.Connect(bank.GetOutputPort("motor_angle"),
              est.GetInputPort("motor_angle"))
    b.Connect(joint_position_port,
              est.GetInputPort("joint_position_measured"))
    b.Connect(joint_position_port, imp.GetInputPort("joint_position"))
    v_port = ("joint_velocity_estimated" if velocity == "sea" else
              "joint_velocity_encoder")
    b.Connect(est.GetOutputPort(v_port), imp.GetInputPort("joint_velocity"))
    b.Connect(est.GetOutputPort("actuator_velocity_estimated"),
              imp.GetInputPort("actuator_velocity"))
    b.Connect(imp.GetOutputPort("force_desired"),
              fc.GetInputPort("force_desired"))
    b.Connect(bank.GetOutputPort("load_cell_force"),
              fc.GetInputPort("force_measured"))
    b.Connect(fc.GetOutputPort("motor_current"),
              bank.GetInputPort("motor_current"))


def initialize_sea_leg_chain(chain: SeaLegChain, root_context, q_leg,
                             *, stiffness=None, damping=None) -> None:
    """Starts the chain at rest at joint positions ``q_leg``: springs
    unloaded, the impedance setpoints holding ``q_leg``."""
    bank_ctx = chain.bank.GetMyMutableContextFromRoot(root_context)
    chain.bank.set_initial_state(bank_ctx, np.asarray(q_leg), 0.0)
    imp_ctx = chain.impedance.GetMyMutableContextFromRoot(root_context)
    chain.impedance.set_setpoints(imp_ctx, q_d=np.asarray(q_leg),
                                  stiffness=stiffness, damping=damping)
    fc_ctx = chain.force_controller.GetMyMutableContextFromRoot(root_context)
    chain.force_controller.set_initial_state(fc_ctx, 0.0)


def add_matrix(builder, matrix, name):
    system = builder.AddSystem(MatrixGain(np.asarray(matrix, dtype=float)))
    system.set_name(name)
    return system

