"""The station: THOR, its world, its actuation and its sensors.

``make_station(scenario)`` returns a Diagram named ``"station"``, the robot
side of every diagram, with the port vocabulary of ARCHITECTURE.md:

.. pydrake_system::

    name: station
    input_ports:
    - joint_position_desired      (30, rad)
    - joint_velocity_desired      (30, rad/s)
    - joint_torque_feedforward    (30, N m)
    - joint_stiffness             (30, N m/rad)
    - joint_damping               (30, N m s/rad)
    output_ports:
    - joint_position_measured     (30, rad; 15-bit absolute encoders)
    - joint_velocity_estimated    (30, rad/s)
    - joint_torque_estimated      (30, N m)
    - imu_orientation             (4, quaternion wxyz of the AHRS frame)
    - imu_angular_velocity        (3, rad/s, in the AHRS frame)
    - foot_wrench_left            (6, [torque; force], see conventions)
    - foot_wrench_right           (6)
    - plant_state_true            (cheat: the plant's [q; v])
    - contact_results             (cheat: the plant's ContactResults)
    - rejected_setpoints          (1, count of non-finite setpoints
                                   rejected: entries, or whole bus frames)
    - bus_frames_dropped          (1, count of setpoint frames lost on
                                   the bus; 0 with ideal actuation)
    - actuator_over_rating_s      (12, s each leg actuator spent above its
                                   640 N continuous rating; cheat)
    - actuator_force_peak_n       (12, N, peak |force| per leg actuator)
    - sensor_frames_dropped       (4, count of sensor frames lost per
                                   StationSensors.DROPOUT_GROUPS)

All joint vectors are in ``conventions.CONTROLLED_JOINTS`` order.  The cheat
ports are for metrics, plots and tests only; controllers never read them.
"""

import contextlib
import dataclasses
import logging
import math
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    ExternallyAppliedSpatialForce,
    MultibodyPlantConfig,
)
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from thor_drake import conventions as cv
from thor_drake import model
from thor_drake.errors import ThorInputError
from thor_drake.world.terrain import FootMaterial, add_terrain

NUM = cv.NUM_CONTROLLED


class IdealJointImpedance(LeafSystem):
    """Ideal actuation: the joint impedance law of eq. 2.20 as joint torque.

    Every ``period`` seconds (the 500 Hz bus, Sec. 2.3.2) it computes

        tau = K (q_d - q) + B (qdot_d - qdot) + tau_ff          # (eq. 2.20)

    from the true joint state, clamps it at the effort limits and holds it
    until the next tick.  A non-finite setpoint entry is rejected: that
    joint keeps its last torque and the rejection is counted.

    .. pydrake_system::

        name: IdealJointImpedance
        input_ports:
        - joint_position_desired
        - joint_velocity_desired
        - joint_torque_feedforward
        - joint_stiffness
        - joint_damping
        - plant_state
        output_ports:
        - actuation          (the plant's actuation vector)
        - joint_torque       (30, the applied torques, port order)
        - rejected_setpoints (1, count of rejected non-finite entries)
    """

    def __init__(self, *, joint_map: model.JointMap, num_actuators: int,
                 num_positions: int, num_velocities: int, period: float):
        super().__init__()
        self._q = joint_map.q_index
        self._v = num_positions + joint_map.v_index
        self._act = joint_map.actuator_index
        self._limit = joint_map.effort
        self._num_actuators = num_actuators
        self._inputs = []
        for name in ("joint_position_desired", "joint_velocity_desired",
                     "joint_torque_feedforward", "joint_stiffness",
                     "joint_damping"):
            self._inputs.append(self.DeclareVectorInputPort(name, NUM))
        self._state_port = self.DeclareVectorInputPort(
            "plant_state", num_positions + num_velocities)
        self._tau = self.DeclareDiscreteState(NUM)
        self._rejected = self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareVectorOutputPort(
            "actuation", num_actuators, self._calc_actuation,
            prerequisites_of_calc={self.xd_ticket()})
        self.DeclareStateOutputPort("joint_torque", self._tau)
        self.DeclareStateOutputPort("rejected_setpoints", self._rejected)

    def _update(self, context, discrete_state):
        x = self._state_port.Eval(context)
        qd, vd, ff, k, b = (p.Eval(context) for p in self._inputs)
        q = x[self._q]
        v = x[self._v]
        tau = k * (qd - q) + b * (vd - v) + ff  # (eq. 2.20)
        last = context.get_discrete_state(self._tau).get_value()
        bad = ~np.isfinite(tau)
        if bad.any():
            tau = np.where(bad, last, tau)
            count = context.get_discrete_state(self._rejected).get_value()
            discrete_state.set_value(self._rejected,
                                     count + np.count_nonzero(bad))
        discrete_state.set_value(self._tau,
                                 np.clip(tau, -self._limit, self._limit))

    def _calc_actuation(self, context, output):
        u = np.zeros(self._num_actuators)
        u[self._act] = context.get_discrete_state(self._tau).get_value()
        output.SetFromVector(u)


class StationSensors(LeafSystem):
    """Joint encoders, AHRS and foot F/T sensors, sampled at ``period``.

    - Joint encoders: absolute, ``encoder_bits`` per turn (quantized q);
      the velocity estimate is their first difference through a first-order
      low-pass filter (Sec. 3.6.2's encoder-derivative option), except for
      the leg joints when ``leg_velocity_input`` is set (SEA actuation: the
      eq. 2.14 estimate of the motor controllers, sampled here).
    - AHRS on the pelvis: orientation (quaternion wxyz, perturbed by a small
      random rotation) and body-frame angular velocity plus white noise.
    - Foot F/T: the reaction wrench in the ``*_foot_ft`` weld, negated so it
      is the wrench of the ground side on the foot (conventions), plus white
      noise.
    Noise comes from the ``noise`` input (18 standard normal samples per
    tick: a Drake RandomSource, seeded through the Context); it is scaled
    here.

    Dropouts (``dropout_probability`` > 0): each tick, each of the
    :data:`DROPOUT_GROUPS` is lost when its entry of the ``dropout_sample``
    input (uniform in [0, 1)) is below the probability; its outputs then
    hold the previous frame (the encoder velocity filter holds too).  The
    first frame is never lost.  ``sensor_frames_dropped`` counts the lost
    frames per group.
    """

    #: The sensor groups that drop out together, in ``dropout_sample`` and
    #: ``sensor_frames_dropped`` order.
    DROPOUT_GROUPS = ("joints", "ahrs", "ft_left", "ft_right")

    def __init__(self, *, plant, joint_map: model.JointMap, period: float,
                 encoder_bits: int, velocity_filter_hz: float,
                 noise_scales: np.ndarray, leg_velocity_input: bool = False,
                 dropout_probability: float = 0.0):
        super().__init__()
        self._p_drop = float(dropout_probability)
        self._nq = plant.num_positions()
        self._q = joint_map.q_index
        self._res = 2 * np.pi / (2 ** encoder_bits)
        self._period = period
        self._alpha = float(np.exp(-2 * np.pi * velocity_filter_hz * period))
        self._scales = np.asarray(noise_scales, dtype=float)
        self._ft_index = [int(plant.GetJointByName(
            cv.FT_WELD_JOINTS[f]).index()) for f in cv.FEET]
        pelvis = plant.GetBodyByName(cv.PELVIS_BODY)
        if not pelvis.is_floating_base_body():
            raise ThorInputError("the station needs the floating-base model")
        self._quat = pelvis.floating_positions_start()
        self._omega = self._nq + pelvis.floating_velocities_start_in_v()
        self._state_port = self.DeclareVectorInputPort(
            "plant_state", plant.num_multibody_states())
        self._reaction_port = self.DeclareAbstractInputPort(
            "reaction_forces",
            AbstractValue.Make([SpatialForce()] * plant.num_joints()))
        self._torque_port = self.DeclareVectorInputPort("joint_torque", NUM)
        self._noise_port = self.DeclareVectorInputPort("noise", 18)
        self._leg_v_port = None
        if leg_velocity_input:
            # SEA actuation: the motor controllers' eq. 2.14 estimate.
            self._leg_v_port = self.DeclareVectorInputPort(
                "leg_velocity", len(cv.LEG_JOINTS))
        self._qm = self.DeclareDiscreteState(NUM)
        self._vm = self.DeclareDiscreteState(NUM)
        self._tm = self.DeclareDiscreteState(NUM)
        self._imu_q = self.DeclareDiscreteState(np.array([1.0, 0, 0, 0]))
        self._imu_w = self.DeclareDiscreteState(3)
        self._ft = [self.DeclareDiscreteState(6) for _ in cv.FEET]
        self._initialized = self.DeclareDiscreteState(1)
        ng = len(self.DROPOUT_GROUPS)
        self._dropped = self.DeclareDiscreteState(ng)
        self._dropout_port = None
        if self._p_drop > 0.0:
            self._dropout_port = self.DeclareVectorInputPort(
                "dropout_sample", ng)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)
        self.DeclareStateOutputPort("joint_position_measured", self._qm)
        self.DeclareStateOutputPort("joint_velocity_estimated", self._vm)
        self.DeclareStateOutputPort("joint_torque_estimated", self._tm)
        self.DeclareStateOutputPort("imu_orientation", self._imu_q)
        self.DeclareStateOutputPort("imu_angular_velocity", self._imu_w)
        self.DeclareStateOutputPort("foot_wrench_left", self._ft[0])
        self.DeclareStateOutputPort("foot_wrench_right", self._ft[1])
        self.DeclareStateOutputPort("sensor_frames_dropped", self._dropped)

    def _update(self, context, ds):
        first = context.get_discrete_state(self._initialized).get_value()[0]
        lost = (False,) * len(self.DROPOUT_GROUPS)
        if self._dropout_port is not None and first != 0.0:
            lost = tuple(self._dropout_port.Eval(context) < self._p_drop)
            if any(lost):
                count = context.get_discrete_state(self._dropped).get_value()
                ds.set_value(self._dropped, count + np.array(lost, float))
        x = self._state_port.Eval(context)
        n = self._noise_port.Eval(context) * self._scales
        if not lost[0]:
            self._update_joints(context, ds, x, first)
        if not lost[1]:
            quat = x[self._quat:self._quat + 4]
            quat = quat / np.linalg.norm(quat)
            R = _quat_to_rot(quat)
            w_body = R.T @ x[self._omega:self._omega + 3]
            ds.set_value(self._imu_q, _quat_mul(quat, _small_quat(n[0:3])))
            ds.set_value(self._imu_w, w_body + n[3:6])
        if not (lost[2] and lost[3]):
            forces = self._reaction_port.Eval(context)
            for k, idx in enumerate(self._ft_index):
                if lost[2 + k]:
                    continue
                F = forces[idx]  # F_CJc_Jc: on the sole, at the sensor frame
                wrench = -F.get_coeffs()          # [torque; force]
                ds.set_value(self._ft[k], wrench + n[6 + 6 * k:12 + 6 * k])

    def _update_joints(self, context, ds, x, first):
        qm = np.round(x[self._q] / self._res) * self._res
        if first == 0.0:
            vm = np.zeros(NUM)
        else:
            prev = context.get_discrete_state(self._qm).get_value()
            vf = context.get_discrete_state(self._vm).get_value()
            vm = self._alpha * vf + (1 - self._alpha) * (qm - prev) / \
                self._period
        if self._leg_v_port is not None:
            vm = vm.copy()
            vm[:len(cv.LEG_JOINTS)] = self._leg_v_port.Eval(context)
        ds.set_value(self._initialized, [1.0])
        ds.set_value(self._qm, qm)
        ds.set_value(self._vm, vm)
        ds.set_value(self._tm, self._torque_port.Eval(context))


def _quat_to_rot(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _quat_mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def _small_quat(rotvec):
    x, y, z = float(rotvec[0]), float(rotvec[1]), float(rotvec[2])
    angle = math.sqrt(x * x + y * y + z * z)
    if angle < 1e-12:
        return np.array([1.0, 0, 0, 0])
    s = math.sin(angle / 2)
    return np.array([math.cos(angle / 2), s * (x / angle), s * (y / angle),
                     s * (z / angle)])


class PushForce(LeafSystem):
    """A constant world-frame force at a point of a body, during a time
    window.

    The point ``point_m`` is given in the body frame (p_BoBq_B), so the
    push also exerts the moment of the force about the body origin (and
    about the CoM) that a push at that point would.

    Output ``spatial_forces``: list of ExternallyAppliedSpatialForce for
    the plant's ``applied_spatial_force`` input.
    """

    def __init__(self, *, body_index, time_s, duration_s, force_n,
                 point_m=(0.0, 0.0, 0.0)):
        super().__init__()
        self._body = body_index
        self._t0, self._t1 = time_s, time_s + duration_s
        self._force = np.asarray(force_n, dtype=float)
        self._point = np.asarray(point_m, dtype=float)
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc)

    def _calc(self, context, output):
        f = ExternallyAppliedSpatialForce()
        f.body_index = self._body
        f.p_BoBq_B = self._point
        t = context.get_time()
        on = self._t0 <= t < self._t1
        f.F_Bq_W = SpatialForce(np.zeros(3),
                                self._force if on else np.zeros(3))
        output.set_value([f])


#: The entries of ContactMonitor's ``contact_summary`` output, in order.
CONTACT_SUMMARY = (
    "force_z_n",          # total vertical contact force on THOR (N)
    "non_foot_contact",   # 1 if a THOR body other than a sole touches
    "pelvis_z_m",         # pelvis origin height in world (m)
    "num_contacts",       # number of THOR contacts (point pairs/surfaces)
    "force_z_left_n",     # vertical contact force on the left sole (N)
    "force_z_right_n",    # the same, right sole (N)
    "contact_left",       # 1 if the left sole touches anything, else 0
    "contact_right",      # the same, right sole
)


class ContactMonitor(LeafSystem):
    """Contact summary for metrics (a cheat: uses the true contacts).

    Output ``contact_summary`` (8), the entries named in
    :data:`CONTACT_SUMMARY`: total vertical contact force, the non-foot
    contact flag, pelvis height, contact count, and per sole the vertical
    contact force and a contact flag (any contact pair or surface on the
    sole, whatever its force).
    """

    def __init__(self, *, plant, robot_instance, inspector):
        super().__init__()
        self._plant = plant
        self._inspector = inspector
        self._robot = {int(b) for b in plant.GetBodyIndices(robot_instance)}
        self._feet = {int(plant.GetBodyByName(cv.SOLE_BODIES[f]).index()):
                      k for k, f in enumerate(cv.FEET)}
        pelvis = plant.GetBodyByName(cv.PELVIS_BODY)
        self._pelvis_z = pelvis.floating_positions_start() + 6
        self._geometry_body = {}     # geometry id value -> body index
        self._contacts = self.DeclareAbstractInputPort(
            "contact_results", AbstractValue.Make(_empty_contact_results()))
        self._state = self.DeclareVectorInputPort(
            "plant_state", plant.num_multibody_states())
        self.DeclareVectorOutputPort("contact_summary", len(CONTACT_SUMMARY),
                                     self._calc)

    def _body_of_geometry(self, gid):
        # Fixed once the plant is finalized: looked up once per geometry.
        key = gid.get_value()
        body = self._geometry_body.get(key)
        if body is None:
            body = int(self._plant.GetBodyFromFrameId(
                self._inspector.GetFrameId(gid)).index())
            self._geometry_body[key] = body
        return body

    def _calc(self, context, output):
        results = self._contacts.Eval(context)
        fz = 0.0
        foot_fz = [0.0, 0.0]
        foot_touch = [0.0, 0.0]
        non_foot = 0.0
        count = 0
        pairs = []
        for i in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(i)
            pairs.append((int(info.bodyA_index()), int(info.bodyB_index()),
                          info.contact_force()))
        if results.num_hydroelastic_contacts():
            for i in range(results.num_hydroelastic_contacts()):
                info = results.hydroelastic_contact_info(i)
                s = info.contact_surface()
                a = self._body_of_geometry(s.id_M())
                b = self._body_of_geometry(s.id_N())
                # F_Ac_W is the force on body A (geometry M).
                pairs.append((b, a, info.F_Ac_W().translational()))
        for a, b, f_on_b in pairs:
            a_robot, b_robot = a in self._robot, b in self._robot
            if a_robot == b_robot:
                continue
            body = b if b_robot else a
            f = f_on_b if b_robot else -f_on_b
            count += 1
            fz += f[2]
            if body in self._feet:
                foot_fz[self._feet[body]] += f[2]
                foot_touch[self._feet[body]] = 1.0
            else:
                non_foot = 1.0
        z = self._state.Eval(context)[self._pelvis_z]
        output.SetFromVector([fz, non_foot, z, count, *foot_fz,
                              *foot_touch])


def _empty_contact_results():
    from pydrake.multibody.plant import ContactResults

    return ContactResults()


@contextlib.contextmanager
def quiet_drake_warnings():
    """Silences Drake's log warnings inside the block.

    Creating a context of a plant with a half-space makes Drake warn that
    rigid half spaces take no part in deformable contact; THOR's world has
    no deformable body, so the warning is noise for users.
    """
    logger = logging.getLogger("drake")
    level = logger.level
    logger.setLevel(logging.ERROR)
    try:
        yield
    finally:
        logger.setLevel(level)


@dataclass
class StationInfo:
    """Handles a caller needs after building the station."""
    plant: object
    scene_graph: object
    robot_instance: object
    joint_map: model.JointMap
    terrain: object
    impedance: object
    sensors: StationSensors
    sea_chain: object = None


SETPOINT_PORTS = ("joint_position_desired", "joint_velocity_desired",
                  "joint_torque_feedforward", "joint_stiffness",
                  "joint_damping")


@dataclass
class _Actuation:
    inputs: dict              # setpoint name -> input port to export
    joint_torque: object      # (30) port: torque estimate per joint
    leg_velocity: object      # (12) port or None: leg velocity estimate
    rejected: object          # (1) port: rejected setpoint count
    frames_dropped: object    # (1) port: setpoint frames lost on the bus
    impedance: object
    sea_chain: object = None
    leg_actuator_force: object = None   # (12) port: SEA forces, or None


def _add_ideal_actuation(b, plant, robot, jm, cfg) -> _Actuation:
    """eq. 2.20 at the bus rate as ideal joint torques."""
    imp = b.AddSystem(IdealJointImpedance(
        joint_map=jm, num_actuators=plant.num_actuators(),
        num_positions=plant.num_positions(),
        num_velocities=plant.num_velocities(), period=1.0 / cfg.bus_rate_hz))
    imp.set_name("joint_impedance")
    b.Connect(plant.get_state_output_port(), imp.GetInputPort("plant_state"))
    # The held torques into the actuator vector through a C++ gain (the
    # same map as the system's own "actuation" output, without a Python
    # call per plant step).
    from thor_drake.actuation.sea_chain import add_matrix

    A = np.zeros((plant.num_actuators(), NUM))
    A[jm.actuator_index, np.arange(NUM)] = 1.0
    actuation = add_matrix(b, A, "actuation_map")
    b.Connect(imp.GetOutputPort("joint_torque"), actuation.get_input_port())
    b.Connect(actuation.get_output_port(), plant.get_actuation_input_port())
    # Hands: the plant's PD holds them at zero.
    b.Connect(b.AddSystem(ConstantVectorSource(np.zeros(
        2 * plant.num_actuated_dofs(robot)))).get_output_port(),
        plant.get_desired_state_input_port(robot))
    # Ideal actuation samples the setpoints at the bus rate, losslessly.
    no_loss = b.AddSystem(ConstantVectorSource([0.0]))
    no_loss.set_name("bus_frames_dropped")
    return _Actuation(
        inputs={n: imp.GetInputPort(n) for n in SETPOINT_PORTS},
        joint_torque=imp.GetOutputPort("joint_torque"), leg_velocity=None,
        rejected=imp.GetOutputPort("rejected_setpoints"),
        frames_dropped=no_loss.get_output_port(), impedance=imp)


def _add_sea_actuation(b, plant, robot, jm, cfg) -> _Actuation:
    """Bus -> joint impedance -> force loop -> SEAs for the legs; stiff
    PD servos for the upper body (see thor_drake.actuation.sea_chain)."""
    from pydrake.common import RandomDistribution
    from pydrake.systems.primitives import Adder, Multiplexer, RandomSource

    from thor_drake.actuation.bus import CanBus
    from thor_drake.actuation.sea_chain import (
        add_matrix, add_sea_leg_chain, selector)

    n_leg = len(cv.LEG_JOINTS)
    nx = plant.num_multibody_states()
    nq = plant.num_positions()
    legs = np.arange(n_leg)           # leg joints lead CONTROLLED_JOINTS
    upper = np.arange(n_leg, cv.NUM_CONTROLLED)
    initial = {"joint_position_desired": model.nominal_joint_positions(),
               "joint_velocity_desired": 0.0,
               "joint_torque_feedforward": 0.0, "joint_stiffness": 0.0,
               "joint_damping": 0.0}
    bus = b.AddSystem(CanBus(
        signals=[(n, cv.NUM_CONTROLLED, initial[n]) for n in SETPOINT_PORTS],
        config=cfg.bus))
    bus.set_name("can_bus")
    if cfg.bus.drop_probability > 0:
        u = b.AddSystem(RandomSource(RandomDistribution.kUniform, 1,
                                     1.0 / cfg.bus.rate_hz))
        u.set_name("can_bus_loss")
        b.Connect(u.get_output_port(), bus.GetInputPort("uniform_sample"))
    else:
        b.Connect(b.AddSystem(ConstantVectorSource([1.0])).get_output_port(),
                  bus.GetInputPort("uniform_sample"))
    leg_rows = np.concatenate([jm.q_index[legs], nq + jm.v_index[legs]])
    leg_state = add_matrix(b, selector(leg_rows, nx), "leg_state")
    b.Connect(plant.get_state_output_port(), leg_state.get_input_port())
    chain = add_sea_leg_chain(b, config=cfg,
                              leg_state_port=leg_state.get_output_port())
    pick_legs = selector(legs, cv.NUM_CONTROLLED)
    for name in SETPOINT_PORTS:
        g = add_matrix(b, pick_legs, f"{name}_legs")
        b.Connect(bus.GetOutputPort(name), g.get_input_port())
        b.Connect(g.get_output_port(), chain.impedance.GetInputPort(name))
    # Actuation: SEA torques into the leg actuators, feedforward torques
    # into the upper-body servos (added to their PD).
    mux = b.AddSystem(Multiplexer([n_leg, cv.NUM_CONTROLLED]))
    b.Connect(chain.bank.GetOutputPort("joint_torque"), mux.get_input_port(0))
    b.Connect(bus.GetOutputPort("joint_torque_feedforward"),
              mux.get_input_port(1))
    A = np.zeros((plant.num_actuators(), n_leg + cv.NUM_CONTROLLED))
    A[jm.actuator_index[legs], legs] = 1.0
    A[jm.actuator_index[upper], n_leg + upper] = 1.0
    actuation = add_matrix(b, A, "actuation_map")
    b.Connect(mux.get_output_port(), actuation.get_input_port())
    b.Connect(actuation.get_output_port(), plant.get_actuation_input_port())
    # Servo targets, [q_d; v_d] in actuator order (hands held at zero).
    dmux = b.AddSystem(Multiplexer([cv.NUM_CONTROLLED, cv.NUM_CONTROLLED]))
    b.Connect(bus.GetOutputPort("joint_position_desired"),
              dmux.get_input_port(0))
    b.Connect(bus.GetOutputPort("joint_velocity_desired"),
              dmux.get_input_port(1))
    na = plant.num_actuators()
    D = np.zeros((2 * na, 2 * cv.NUM_CONTROLLED))
    D[jm.actuator_index[upper], upper] = 1.0
    D[na + jm.actuator_index[upper], cv.NUM_CONTROLLED + upper] = 1.0
    desired = add_matrix(b, D, "servo_targets")
    b.Connect(dmux.get_output_port(), desired.get_input_port())
    b.Connect(desired.get_output_port(),
              plant.get_desired_state_input_port(robot))
    # Torque estimates: J^T f from the load cells (legs), the commanded
    # feedforward (upper body).
    tmux = b.AddSystem(Multiplexer([n_leg, cv.NUM_CONTROLLED]))
    b.Connect(chain.estimator.GetOutputPort("joint_torque_estimated"),
              tmux.get_input_port(0))
    b.Connect(bus.GetOutputPort("joint_torque_feedforward"),
              tmux.get_input_port(1))
    T = np.zeros((cv.NUM_CONTROLLED, n_leg + cv.NUM_CONTROLLED))
    T[legs, legs] = 1.0
    T[upper, n_leg + upper] = 1.0
    torque = add_matrix(b, T, "joint_torque_estimate")
    b.Connect(tmux.get_output_port(), torque.get_input_port())
    # Rejected setpoints: non-finite entries at the motor controllers and
    # non-finite frames at the bus.  Frames lost on the bus are counted
    # apart (bus_frames_dropped).
    rejected = b.AddSystem(Adder(2, 1))
    rejected.set_name("rejected_setpoints")
    b.Connect(chain.impedance.GetOutputPort("setpoints_rejected"),
              rejected.get_input_port(0))
    b.Connect(bus.GetOutputPort("frames_rejected"),
              rejected.get_input_port(1))
    velocity = None
    if cfg.velocity_estimate == "sea":
        velocity = chain.estimator.GetOutputPort("joint_velocity_estimated")
    return _Actuation(
        inputs={n: bus.GetInputPort(n) for n in SETPOINT_PORTS},
        joint_torque=torque.get_output_port(), leg_velocity=velocity,
        rejected=rejected.get_output_port(),
        frames_dropped=bus.GetOutputPort("frames_dropped"),
        impedance=chain.impedance, sea_chain=chain,
        leg_actuator_force=chain.bank.GetOutputPort("actuator_force"))


def _add_rating_monitor(b, plant, jm, act, period):
    """Time above the continuous rating per leg actuator (Table 2.2): the
    SEA spring forces, or J^-T tau of the ideal leg torques."""
    from thor_drake.actuation.mechanisms import make_leg_actuation
    from thor_drake.actuation.ratings import ActuatorRatingMonitor
    from thor_drake.actuation.sea_chain import add_matrix, selector

    if act.leg_actuator_force is not None:
        monitor = b.AddSystem(ActuatorRatingMonitor(period=period))
        b.Connect(act.leg_actuator_force,
                  monitor.GetInputPort("actuator_force"))
    else:
        legs = np.arange(len(cv.LEG_JOINTS))   # leg joints lead the order
        monitor = b.AddSystem(ActuatorRatingMonitor(
            period=period, geometry=make_leg_actuation()))
        tau = add_matrix(b, selector(legs, cv.NUM_CONTROLLED),
                         "leg_torque")
        b.Connect(act.joint_torque, tau.get_input_port())
        b.Connect(tau.get_output_port(), monitor.GetInputPort("joint_torque"))
        q = add_matrix(b, selector(jm.q_index[legs],
                                   plant.num_multibody_states()),
                       "leg_position")
        b.Connect(plant.get_state_output_port(), q.get_input_port())
        b.Connect(q.get_output_port(), monitor.GetInputPort("joint_position"))
    monitor.set_name("actuator_rating")
    return monitor


def _walk_footholds(scenario):
    """Sole centres of a walking scenario's plan (for terrain features
    placed under the footholds, e.g. loose stones), or None."""
    from thor_drake.control.step import Walk, plan_sole_centers

    behavior = getattr(scenario.controller, "behavior", None)
    if isinstance(behavior, Walk) and behavior.plan:
        return plan_sole_centers(behavior)
    return None


def add_world_plant(b, scenario, *, pd_gains=None):
    """THOR and its terrain in a finalized plant added to builder ``b``.

    The plant settings (time step, contact model, discrete approximation),
    the sole contact and the terrain all come from ``scenario``; the
    station and the bare-plant benchmark (``thor-drake bench sim``) share
    this recipe, so both simulate the same plant.

    Args:
        pd_gains: optional {joint name: (kp, kd)} for the plant's own PD
            actuators (see :func:`thor_drake.model.add_thor`).

    Returns:
        (plant, scene_graph, robot model instance, terrain).
    """
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(
        time_step=scenario.plant.time_step,
        contact_model=scenario.plant.contact_model,
        discrete_contact_approximation=(
            scenario.plant.discrete_contact_approximation),
        # Output ports from the current state, not sampled at the last step:
        # the SEA bank's spring torque is a direct function of the joint
        # angles, and sampled outputs pump energy into the stiff ankle modes
        # (docs/sea.md).
        use_sampled_output_ports=False), b)
    plant.set_name("plant")
    robot = model.add_thor(plant, "sim", pd_gains=pd_gains)
    foot = FootMaterial()
    model.set_sole_contact(plant, scene_graph, robot,
                           scenario.plant.contact_model, foot,
                           scenario.plant.sole)
    terrain = add_terrain(plant, scene_graph, scenario.terrain,
                          random_seed=scenario.random_seed, foot=foot,
                          contact_model=scenario.plant.contact_model,
                          footholds=_walk_footholds(scenario),
                          prefix="terrain")
    model.filter_self_collisions(plant, scene_graph, robot)
    plant.Finalize()
    return plant, scene_graph, robot, terrain


def make_station(scenario):
    """Builds the station diagram for ``scenario``.

    Returns:
        (station Diagram, StationInfo).  The Diagram is named "station".
    """
    from pydrake.systems.primitives import RandomSource
    from pydrake.common import RandomDistribution

    from thor_drake.actuation.sea_chain import SeaActuation

    sea = isinstance(scenario.actuation, SeaActuation)
    b = DiagramBuilder()
    pd_gains = None
    if sea:
        a = scenario.actuation
        pd_gains = {j: (a.servo_stiffness, a.servo_damping)
                    for j in cv.UPPER_BODY_JOINTS}
    plant, scene_graph, robot, terrain = add_world_plant(
        b, scenario, pd_gains=pd_gains)
    jm = model.JointMap.make(plant, model_instance=robot)
    if sea:
        # Every random element follows the scenario's seed: the load-cell
        # noise too.
        a = scenario.actuation
        a = dataclasses.replace(a, sea=dataclasses.replace(
            a.sea, seed=scenario.random_seed,
            load_cell_noise_rms=a.sea.load_cell_noise_rms
            * scenario.sensors.noise_scale))
        act = _add_sea_actuation(b, plant, robot, jm, a)
    else:
        act = _add_ideal_actuation(b, plant, robot, jm, scenario.actuation)

    sc = scenario.sensors
    scales = np.concatenate([
        np.full(3, sc.ahrs_orientation_noise_rad),
        np.full(3, sc.ahrs_gyro_noise_rad_s),
        np.tile(np.concatenate([np.full(3, sc.ft_torque_noise_nm),
                                np.full(3, sc.ft_force_noise_n)]), 2)]) \
        * sc.noise_scale
    sensor_period = 1.0 / sc.rate_hz
    sensors = b.AddSystem(StationSensors(
        plant=plant, joint_map=jm, period=sensor_period,
        encoder_bits=sc.encoder_bits,
        velocity_filter_hz=sc.joint_velocity_filter_hz,
        noise_scales=scales if sc.noise else np.zeros(18),
        leg_velocity_input=act.leg_velocity is not None,
        dropout_probability=sc.dropout_probability))
    sensors.set_name("sensors")
    b.Connect(plant.get_state_output_port(),
              sensors.GetInputPort("plant_state"))
    b.Connect(plant.get_reaction_forces_output_port(),
              sensors.GetInputPort("reaction_forces"))
    b.Connect(act.joint_torque, sensors.GetInputPort("joint_torque"))
    if act.leg_velocity is not None:
        b.Connect(act.leg_velocity, sensors.GetInputPort("leg_velocity"))
    if sc.noise:
        noise = b.AddSystem(RandomSource(RandomDistribution.kGaussian, 18,
                                         sensor_period))
        noise.set_name("sensor_noise")
        b.Connect(noise.get_output_port(), sensors.GetInputPort("noise"))
    else:
        b.Connect(b.AddSystem(ConstantVectorSource(np.zeros(18)))
                  .get_output_port(), sensors.GetInputPort("noise"))

    if scenario.push is not None:
        p = scenario.push
        if not plant.HasBodyNamed(p.body, robot):
            raise ThorInputError(f"push.body: THOR has no body {p.body!r}")
        from thor_drake.scenario import push_point

        push = b.AddSystem(PushForce(
            body_index=plant.GetBodyByName(p.body, robot).index(),
            time_s=p.time_s, duration_s=p.duration_s, force_n=p.force_n,
            point_m=push_point(p)))
        push.set_name("push")
        b.Connect(push.get_output_port(),
                  plant.get_applied_spatial_force_input_port())

    for name in SETPOINT_PORTS:
        b.ExportInput(act.inputs[name], name)
    for name in ("joint_position_measured", "joint_velocity_estimated",
                 "joint_torque_estimated", "imu_orientation",
                 "imu_angular_velocity", "foot_wrench_left",
                 "foot_wrench_right"):
        b.ExportOutput(sensors.GetOutputPort(name), name)
    b.ExportOutput(plant.get_state_output_port(), "plant_state_true")
    b.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    b.ExportOutput(act.rejected, "rejected_setpoints")
    b.ExportOutput(act.frames_dropped, "bus_frames_dropped")
    # Sampled like the other run metrics (J^-T tau costs ~0.2 ms a call).
    rating = _add_rating_monitor(b, plant, jm, act,
                                 scenario.metrics.sample_period_s)
    for name in ("actuator_over_rating_s", "actuator_force_peak_n"):
        b.ExportOutput(rating.GetOutputPort(name), name)
    b.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    b.ExportOutput(sensors.GetOutputPort("sensor_frames_dropped"),
                   "sensor_frames_dropped")
    if sc.dropout_probability > 0.0:
        # Added last, so the other random sources draw their seeds as in
        # a run without dropouts.
        dropout = b.AddSystem(RandomSource(
            RandomDistribution.kUniform, len(StationSensors.DROPOUT_GROUPS),
            sensor_period))
        dropout.set_name("sensor_dropout")
        b.Connect(dropout.get_output_port(),
                  sensors.GetInputPort("dropout_sample"))
    station = b.Build()
    station.set_name("station")
    info = StationInfo(plant=plant, scene_graph=scene_graph,
                       robot_instance=robot, joint_map=jm, terrain=terrain,
                       impedance=act.impedance, sensors=sensors,
                       sea_chain=act.sea_chain)
    return station, info
