"""The whole-body controller recipe: estimator -> behaviour -> WBC.

``controller: !WholeBodyQp {...}`` in a scenario selects this controller.
Its ``behavior`` is a tagged union: ``!Stand {...}`` (the stand behaviour,
Sec. 3.5.1, :mod:`thor_drake.control.stand`) or ``!Walk {plan: ...}`` (the
step behaviour, Sec. 3.5.2, :mod:`thor_drake.control.step`).  A behaviour
turns the plan, the sensors and the estimate into ``TaskReferences``; the
whole-body QP (:mod:`thor_drake.control.wbc`) knows no behaviour.

:func:`add_whole_body_controller` wires, at the controller rate:

    station sensors -> StateEstimator (Sec. 3.6.2) -> behaviour
    -> WholeBodyController (QP, Sec. 3.4) [-> SetpointConditioner] -> station
"""

import dataclasses as dc
from pathlib import Path
from typing import Optional, Union

import numpy as np

from thor_drake.control.model_error import ModelError, validate_model_error
from thor_drake.control.setpoints import SetpointConfig
from thor_drake.control.stand import Stand, validate_stand
from thor_drake.control.step import Walk, validate_walk
from thor_drake.control.wbc import WbcConfig, validate_config
from thor_drake.errors import ThorInputError
from thor_drake.estimation.state_estimator import KalmanEstimator

#: Tagged union of the behaviours: ``behavior: !Stand {}`` or ``!Walk``.
BehaviorConfig = Union[Stand, Walk]


@dc.dataclass
class WholeBodyQp(WbcConfig):
    """The whole-body QP controller (Ch. 3) with a behaviour.

    The fields of the QP itself (rate, solver, weights, gains, limits) are
    those of :class:`thor_drake.control.wbc.WbcConfig`; this adds:

    Attributes:
        estimator: the state estimator (Sec. 3.6.2).
        behavior: ``!Stand {...}`` (balance on both feet or one) or
            ``!Walk {plan: ...}`` (walk a footstep plan).
        setpoints: optional setpoint conditioning on the way to the bus
            (Sec. 3.6.1: torque notch eq. 3.23, velocity and position
            setpoints by leaky integration of the optimized accelerations,
            eq. 3.24).  Unset: the torques go out as optimized, the
            position setpoint is the estimated position and the velocity
            setpoint the estimate advanced by half a tick.
        model_error: how far the controller's model of the link masses,
            inertias and centres of mass is from the plant's (seeded
            random fractions, ``thor_drake/control/model_error.py``);
            shared by the estimator, the behaviour and the QP.  All zero
            (the default): the plant's own parameters, the model error of
            a simulation that builds both from one model file.
    """
    estimator: KalmanEstimator = dc.field(default_factory=KalmanEstimator)
    behavior: BehaviorConfig = dc.field(default_factory=Stand)
    setpoints: Optional[SetpointConfig] = None
    model_error: ModelError = dc.field(default_factory=ModelError)


def validate_whole_body_qp(cfg: WholeBodyQp) -> WholeBodyQp:
    validate_config(cfg)
    validate_model_error(cfg.model_error)
    if not cfg.estimator.rate_hz > 0:
        raise ThorInputError("controller.estimator.rate_hz must be > 0")
    if isinstance(cfg.behavior, Walk):
        validate_walk(cfg.behavior)
    else:
        validate_stand(cfg.behavior)
    return cfg


def resolve_plan_path(cfg, base_dir) -> None:
    """Makes a !Walk plan path given relative to ``base_dir`` absolute."""
    beh = getattr(cfg, "behavior", None)
    if isinstance(beh, Walk) and beh.plan and not Path(beh.plan).is_absolute():
        beh.plan = str((Path(base_dir) / beh.plan).resolve())


def add_whole_body_controller(builder, station, info, scenario):
    """Estimator (Sec. 3.6.2) -> behaviour -> WBC (Sec. 3.4) -> station
    setpoints.  Returns the systems by name."""
    from pydrake.systems.primitives import LogVectorOutput

    from thor_drake import model
    from thor_drake.control.stand import StandBehavior
    from thor_drake.control.step import StepBehavior, load_walk_plan
    from thor_drake.control.wbc import ControllerModel, WholeBodyController
    from thor_drake.estimation.state_estimator import StateEstimator

    cfg = validate_whole_body_qp(scenario.controller)
    s = scenario
    ground = info.terrain.height_at(*s.initial.xy_m)
    cm = ControllerModel(model_error=cfg.model_error)
    q_nom = model.nominal_joint_positions(s.initial.crouch_rad)
    est = builder.AddSystem(StateEstimator(
        config=cfg.estimator, controller_model=cm, ground_height=ground,
        xy=s.initial.xy_m))
    est.set_name("state_estimator")
    period = 1.0 / cfg.rate_hz
    if isinstance(cfg.behavior, Walk):
        plan = load_walk_plan(cfg.behavior)
        beh = builder.AddSystem(StepBehavior(
            config=cfg.behavior, plan=plan, controller_model=cm,
            q_reference=q_nom, period=period, start_xy=s.initial.xy_m,
            start_yaw=s.initial.yaw_rad, ground_height=ground))
        beh.set_name("step_behavior")
        builder.Connect(est.GetOutputPort("state_estimated"),
                        beh.GetInputPort("state_estimated"))
        for f in ("left", "right"):
            builder.Connect(station.GetOutputPort(f"foot_wrench_{f}"),
                            beh.GetInputPort(f"foot_wrench_{f}"))
    else:
        feet, R_pelvis = model.initial_foot_poses(
            cm, q_nom, ground_height=ground, xy=s.initial.xy_m,
            yaw=s.initial.yaw_rad)
        beh = builder.AddSystem(StandBehavior(
            config=cfg.behavior, foot_poses=feet, pelvis_R=R_pelvis,
            q_reference=q_nom, ground_height=ground))
        beh.set_name("stand_behavior")
    wbc = builder.AddSystem(WholeBodyController(
        config=cfg, controller_model=cm, q_initial=q_nom))
    wbc.set_name("wbc")
    for name in ("joint_position_measured", "joint_velocity_estimated",
                 "imu_orientation", "imu_angular_velocity"):
        builder.Connect(station.GetOutputPort(name), est.GetInputPort(name))
    builder.Connect(beh.GetOutputPort("support_state"),
                    est.GetInputPort("support_state"))
    for f in ("left", "right"):
        builder.Connect(station.GetOutputPort(f"foot_wrench_{f}"),
                        est.GetInputPort(f"foot_wrench_{f}"))
    builder.Connect(wbc.GetOutputPort("qdd_optimized"),
                    est.GetInputPort("qdd_optimized"))
    builder.Connect(est.GetOutputPort("state_estimated"),
                    wbc.GetInputPort("state_estimated"))
    builder.Connect(beh.GetOutputPort("task_references"),
                    wbc.GetInputPort("task_references"))
    conditioned = ()
    if cfg.setpoints is not None:
        conditioned = _add_setpoint_conditioner(builder, station, est, wbc,
                                                cm, cfg, q_nom)
    for name in ("joint_position_desired", "joint_velocity_desired",
                 "joint_torque_feedforward", "joint_stiffness",
                 "joint_damping"):
        if name not in conditioned:
            builder.Connect(wbc.GetOutputPort(name),
                            station.GetInputPort(name))
    for port, name in (("solve_status", "log_wbc_status"),
                       ("wbc_log", "log_wbc"),
                       ("cop_optimized", "log_wbc_cop")):
        lg = LogVectorOutput(wbc.GetOutputPort(port), builder, period)
        lg.set_name(name)
    lg = LogVectorOutput(beh.GetOutputPort("support_state"), builder, period)
    lg.set_name("log_support")
    if isinstance(cfg.behavior, Walk):
        for port in ("ecmp_reference", "vrp_reference",
                     "walk_status"):
            lg = LogVectorOutput(beh.GetOutputPort(port), builder, period)
            lg.set_name(f"log_{port}")
        for port, name in (("joint_torque_feedforward", "log_wbc_tau"),
                           ("contact_forces_optimized", "log_wbc_forces")):
            lg = LogVectorOutput(wbc.GetOutputPort(port), builder, period)
            lg.set_name(name)
    return {"estimator": est, "behavior": beh, "wbc": wbc}


def _add_setpoint_conditioner(builder, station, est, wbc, cm, cfg, q_nom):
    """WBC torques and accelerations -> eqs. 3.23-3.24 -> station."""
    from pydrake.systems.primitives import MatrixGain

    from thor_drake.control.setpoints import SetpointConditioner

    cond = builder.AddSystem(SetpointConditioner(
        period=1.0 / cfg.rate_hz, config=cfg.setpoints,
        initial_position=q_nom))
    cond.set_name("setpoint_conditioner")
    nq, nv = cm.nq, cm.nv

    def pick(rows, size, name):
        S = np.zeros((len(rows), size))
        S[np.arange(len(rows)), rows] = 1.0
        g = builder.AddSystem(MatrixGain(S))
        g.set_name(name)
        return g

    qdd = pick(cm.vi, nv, "qdd_joints")
    builder.Connect(wbc.GetOutputPort("qdd_optimized"), qdd.get_input_port())
    q_est = pick(cm.qi, nq + nv, "q_joints_estimated")
    v_est = pick(nq + cm.vi, nq + nv, "v_joints_estimated")
    for g in (q_est, v_est):
        builder.Connect(est.GetOutputPort("state_estimated"),
                        g.get_input_port())
    builder.Connect(wbc.GetOutputPort("joint_torque_feedforward"),
                    cond.GetInputPort("joint_torque_optimized"))
    builder.Connect(qdd.get_output_port(),
                    cond.GetInputPort("joint_acceleration_optimized"))
    builder.Connect(q_est.get_output_port(),
                    cond.GetInputPort("joint_position_estimated"))
    builder.Connect(v_est.get_output_port(),
                    cond.GetInputPort("joint_velocity_estimated"))
    out = ("joint_torque_feedforward", "joint_velocity_desired",
           "joint_position_desired")
    for name in out:
        builder.Connect(cond.GetOutputPort(name), station.GetInputPort(name))
    return out
