"""``build_diagram(scenario)``: a short recipe of ``add_*`` calls.

The full diagram is the station (robot side), the controller (high-level
side) and the instrumentation (loggers, optional Meshcat).  Data flows one
way: controller outputs -> station inputs; station sensor outputs ->
controller inputs.  Cheat ports feed only the instrumentation.
"""

from dataclasses import dataclass

import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from thor_drake import conventions as cv
from thor_drake import model
from thor_drake.errors import ThorInputError
from thor_drake.scenario import (JointGains, PostureHold, Scenario,
                                 WholeBodyQp)
from thor_drake.station import ContactMonitor, StationInfo, make_station


@dataclass
class BuiltDiagram:
    """The built diagram and the handles a runner needs."""
    diagram: object
    station: object
    info: StationInfo
    loggers: dict
    scenario: Scenario

    def plant_context(self, root_context):
        return self.info.plant.GetMyContextFromRoot(root_context)


def joint_gain_vectors(gains: JointGains):
    """Per-joint stiffness and damping vectors (port order)."""
    k = np.zeros(cv.NUM_CONTROLLED)
    b = np.zeros(cv.NUM_CONTROLLED)
    for i, name in enumerate(cv.CONTROLLED_JOINTS):
        if name.endswith("hip_yaw"):
            group = "hip_yaw"
        elif "ankle" in name:
            group = "ankle"
        elif name in cv.LEG_JOINTS:
            group = "leg"
        elif name in cv.WAIST_JOINTS:
            group = "waist"
        elif name in cv.HEAD_JOINTS:
            group = "head"
        elif "wrist" in name:
            group = "wrist"
        elif name.endswith("shoulder_yaw"):
            group = "shoulder_yaw"
        else:
            group = "arm"
        k[i] = getattr(gains, f"{group}_stiffness")
        b[i] = getattr(gains, f"{group}_damping")
    return k, b


def add_posture_hold(builder, station, scenario: Scenario):
    """Constant setpoints: the initial posture under joint impedance."""
    cfg = scenario.controller
    q_d = model.nominal_joint_positions(scenario.initial.crouch_rad)
    k, b = joint_gain_vectors(cfg.gains)
    values = {
        "joint_position_desired": q_d,
        "joint_velocity_desired": np.zeros(cv.NUM_CONTROLLED),
        "joint_torque_feedforward": np.zeros(cv.NUM_CONTROLLED),
        "joint_stiffness": k,
        "joint_damping": b,
    }
    for name, value in values.items():
        src = builder.AddSystem(ConstantVectorSource(value))
        src.set_name(f"{name}_setpoint")
        builder.Connect(src.get_output_port(), station.GetInputPort(name))


def add_controller(builder, station, scenario: Scenario, info=None):
    if isinstance(scenario.controller, PostureHold):
        add_posture_hold(builder, station, scenario)
    elif isinstance(scenario.controller, WholeBodyQp):
        from thor_drake.control.controller import add_whole_body_controller

        add_whole_body_controller(builder, station, info, scenario)
    else:
        raise ThorInputError(
            f"controller {type(scenario.controller).__name__} is not "
            "available")


def add_instrumentation(builder, station, info: StationInfo,
                        scenario: Scenario):
    """Loggers of the true state and a contact summary (cheat ports)."""
    period = scenario.metrics.sample_period_s
    monitor = builder.AddSystem(ContactMonitor(
        plant=info.plant, robot_instance=info.robot_instance,
        inspector=info.scene_graph.model_inspector()))
    monitor.set_name("contact_monitor")
    builder.Connect(station.GetOutputPort("contact_results"),
                    monitor.GetInputPort("contact_results"))
    builder.Connect(station.GetOutputPort("plant_state_true"),
                    monitor.GetInputPort("plant_state"))
    loggers = {
        "state": LogVectorOutput(station.GetOutputPort("plant_state_true"),
                                 builder, period),
        "contact": LogVectorOutput(monitor.get_output_port(), builder,
                                   period),
        "torque": LogVectorOutput(
            station.GetOutputPort("joint_torque_estimated"), builder, period),
    }
    for f in cv.FEET:
        loggers[f"wrench_{f}"] = LogVectorOutput(
            station.GetOutputPort(f"foot_wrench_{f}"), builder, period)
    if _walks(scenario):
        # True foot contact at the plant rate: touchdown latency.
        loggers["contact_fine"] = LogVectorOutput(
            monitor.get_output_port(), builder, scenario.plant.time_step)
    for name, logger in loggers.items():
        logger.set_name(f"log_{name}")
    return loggers


def _walks(scenario) -> bool:
    from thor_drake.control.step import Walk

    return isinstance(getattr(scenario.controller, "behavior", None), Walk)


def add_meshcat(builder, station, info: StationInfo, scenario: Scenario,
                meshcat):
    """Meshcat drawing: geometry, contact forces, the camera and the push.

    The camera follows the pelvis and the push is drawn as an arrow while
    it acts (:mod:`thor_drake.viz.recording`); both read the true plant
    state (a cheat port, for visualization only).
    """
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams
    from pydrake.multibody.meshcat import (ContactVisualizer,
                                           ContactVisualizerParams)

    from thor_drake.viz import recording

    period = scenario.visualization.publish_period_s
    recording.prepare_scene(meshcat)
    params = MeshcatVisualizerParams()
    params.publish_period = period
    MeshcatVisualizer.AddToBuilder(
        builder, station.GetOutputPort("query_object"), meshcat, params)
    if scenario.visualization.show_contact_forces:
        cparams = ContactVisualizerParams()
        cparams.publish_period = period
        cparams.newtons_per_meter = 600.0
        ContactVisualizer.AddToBuilder(
            builder, station.GetOutputPort("contact_results"),
            station.GetOutputPort("query_object"), meshcat, cparams)
    overlays = [("camera", recording.FollowCamera(
        plant=info.plant, meshcat=meshcat, period_s=period,
        robot_instance=info.robot_instance))]
    if scenario.push is not None:
        overlays.append(("push_arrow", recording.PushArrow(
            plant=info.plant, meshcat=meshcat, push=scenario.push,
            period_s=period, robot_instance=info.robot_instance)))
    for name, system in overlays:
        builder.AddSystem(system).set_name(f"meshcat_{name}")
        builder.Connect(station.GetOutputPort("plant_state_true"),
                        system.get_input_port())


def build_diagram(scenario: Scenario, *, meshcat=None) -> BuiltDiagram:
    """Builds the full diagram for ``scenario``."""
    builder = DiagramBuilder()
    station, info = make_station(scenario)
    builder.AddSystem(station)
    add_controller(builder, station, scenario, info)
    loggers = add_instrumentation(builder, station, info, scenario)
    if meshcat is not None:
        add_meshcat(builder, station, info, scenario, meshcat)
    diagram = builder.Build()
    diagram.set_name("thor")
    return BuiltDiagram(diagram=diagram, station=station, info=info,
                        loggers=loggers, scenario=scenario)


def set_initial_conditions(built: BuiltDiagram, root_context) -> None:
    """THOR in the nominal posture, soles ``drop_height_m`` above ground."""
    s = built.scenario
    plant = built.info.plant
    ctx = built.plant_context(root_context)
    ground = built.info.terrain.height_at(*s.initial.xy_m)
    q0 = model.nominal_joint_positions(s.initial.crouch_rad)
    model.set_standing_state(
        plant, ctx, q0, model_instance=built.info.robot_instance,
        ground_height=ground, drop_height=s.initial.drop_height_m,
        xy=s.initial.xy_m, yaw=s.initial.yaw_rad)
    if built.info.sea_chain is not None:
        from thor_drake.actuation.sea_chain import initialize_sea_leg_chain

        initialize_sea_leg_chain(built.info.sea_chain, root_context,
                                 q0[:len(cv.LEG_JOINTS)])
