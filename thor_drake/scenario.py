"""Scenario files: the declarative description of one runnable diagram.

A scenario YAML file (``diagrams/*.yaml``) fills the :class:`Scenario`
dataclass below.  Every field has a default, so a file only lists what
differs.  Swappable parts are tagged unions selected with ``!ClassName``
(the Drake ``examples/hardware_sim`` idiom), e.g. ``terrain: !Grass {}``.
Top-level keys starting with ``_`` are ignored (use them for YAML anchors).

Loading is two-pass: the file, then ``--set dotted.key=value`` overrides,
each type-checked (:mod:`thor_drake.schema`).  The full schema reference,
with units and defaults, is ``docs/scenarios.md``.
"""

import dataclasses as dc
import math
import typing
from typing import Optional, Union

from thor_drake.actuation.sea_chain import SeaActuation
from thor_drake.errors import ThorInputError
from thor_drake.schema import apply_override, load_typed, read_text
from thor_drake.world.terrain import Cement, TerrainConfig, validate_terrain


@dc.dataclass
class PlantSettings:
    """The MultibodyPlant.

    Attributes:
        time_step: plant step (s); discrete SAP.  1 ms (1/1024 would be
            exact in binary, but 1 ms keeps the 500 Hz bus a whole multiple).
        contact_model: "point" (fast; the feet have corner spheres) or
            "hydroelastic_with_fallback".
        discrete_contact_approximation: "sap", "lagged" or "similar".
    """
    time_step: float = 0.001
    contact_model: str = "point"
    discrete_contact_approximation: str = "sap"


@dc.dataclass
class InitialState:
    """Where THOR starts.

    Attributes:
        crouch_rad: hip/knee/ankle pitch crouch angle of the nominal posture
            (knee at twice this); the default stands the CoM at 0.80 m.
        drop_height_m: height of the soles above the ground at t = 0 (m).
        xy_m: pelvis position in the ground plane (m).
        yaw_rad: heading (rad).
    """
    crouch_rad: float = 0.54
    drop_height_m: float = 0.02
    xy_m: list[float] = dc.field(default_factory=lambda: [0.0, 0.0])
    yaw_rad: float = 0.0


@dc.dataclass
class SensorConfig:
    """Station sensor models (noise is seeded by ``Scenario.random_seed``).

    Attributes:
        noise: master switch for all sensor noise.
        encoder_bits: absolute joint encoder resolution (bits per turn);
            15-bit encoders on THOR's hip and ankle joints (Sec. 2.3.4).
        joint_velocity_filter_hz: corner of the first-order filter on the
            differentiated encoder signal (Sec. 3.6.2's encoder derivative;
            50 Hz like D(s) of Sec. 2.3.4).
        ahrs_orientation_noise_rad: AHRS attitude noise, RMS per axis
            (assumption: a MEMS AHRS of the 3DM-GX3 class, about 0.5 deg).
        ahrs_gyro_noise_rad_s: AHRS angular-velocity noise, RMS per axis
            (assumption: 0.01 rad/s).
        ft_force_noise_n: foot F/T force noise, RMS per axis (assumption).
        ft_torque_noise_nm: foot F/T torque noise, RMS per axis (assumption).
        rate_hz: sensor sampling rate (the 500 Hz bus, Sec. 2.3.2).
    """
    noise: bool = True
    encoder_bits: int = 15
    joint_velocity_filter_hz: float = 50.0
    ahrs_orientation_noise_rad: float = 0.0087
    ahrs_gyro_noise_rad_s: float = 0.01
    ft_force_noise_n: float = 1.0
    ft_torque_noise_nm: float = 0.1
    rate_hz: float = 500.0


@dc.dataclass
class IdealActuation:
    """Ideal joint torques: the eq. 2.20 impedance law at the bus rate.

    tau = K (q_d - q) + B (qdot_d - qdot) + tau_ff, computed every
    1/``bus_rate_hz`` from the true joint state, held in between, and
    clamped at the joint effort limits.

    Attributes:
        bus_rate_hz: setpoint bus rate (500 Hz, Sec. 2.3.2).
    """
    bus_rate_hz: float = 500.0


ActuationConfig = Union[IdealActuation, SeaActuation]


@dc.dataclass
class JointGains:
    """Joint stiffness (N m/rad) and damping (N m s/rad) per joint group.

    The impedance law runs explicitly at the 500 Hz bus rate (T = 2 ms) and
    its torque is held over the plant steps in between, so each joint mode
    needs B T / I and K T^2 / I well below the explicit-update limits (a
    pure damper diverges at B T / I = 2).  I is the effective inertia the
    joint drives with the other joints free, 1 / (M^-1)_ii of the plant's
    mass matrix, which can be far below the locked-joint diagonal M_ii.
    At the nominal crouch, arms hanging, base free (docs/metrics.md):

    - shoulder yaw: I = 0.0035 kg m^2 (M_ii = 0.030), hence its own group;
      the arm damping of 3 gave B T / I = 1.7 and a 120 Hz limit cycle at
      the 40 N m effort limit with the wrist yaw.  0.5 gives 0.29.
    - wrist yaw: I = 0.00064 kg m^2, B T / I = 0.16, K T^2 / I = 0.03.
    - ankle roll: I = 0.0031 kg m^2 with the foot in the air, B T / I =
      1.3 and K T^2 / I = 1.0: stable, but the least margin; on the ground
      the ankle drives the whole robot.
    - every other joint: B T / I <= 0.65, K T^2 / I <= 0.5.

    Attributes:
        hip_yaw_stiffness, hip_yaw_damping: hip yaw joints.
        leg_stiffness, leg_damping: hip roll, hip pitch and knee.
        ankle_stiffness, ankle_damping: ankle pitch and roll.
        waist_stiffness, waist_damping: waist yaw and pitch.
        arm_stiffness, arm_damping: shoulder pitch and roll, elbows.
        shoulder_yaw_stiffness, shoulder_yaw_damping: shoulder yaw (light:
            see above).
        wrist_stiffness, wrist_damping: wrists (soft: see above).
        head_stiffness, head_damping: neck yaw and pitch.
    """
    hip_yaw_stiffness: float = 1000.0
    hip_yaw_damping: float = 10.0
    leg_stiffness: float = 2000.0      # hip roll, hip pitch, knee
    leg_damping: float = 40.0
    ankle_stiffness: float = 800.0     # ankle pitch and roll
    ankle_damping: float = 2.0
    waist_stiffness: float = 1000.0
    waist_damping: float = 20.0
    arm_stiffness: float = 150.0       # shoulder pitch/roll, elbow
    arm_damping: float = 3.0
    shoulder_yaw_stiffness: float = 150.0
    shoulder_yaw_damping: float = 0.5
    wrist_stiffness: float = 5.0
    wrist_damping: float = 0.05
    head_stiffness: float = 20.0
    head_damping: float = 0.3


@dc.dataclass
class PostureHold:
    """Holds the initial posture with constant joint impedance setpoints.

    A plant check: no balance control, only stiff joints through the
    station's setpoint ports (zero feedforward).

    Attributes:
        gains: joint impedance gains.
    """
    gains: JointGains = dc.field(default_factory=JointGains)


from thor_drake.control.wbc import WholeBodyQp  # noqa: E402

#: Tagged union: ``controller: !PostureHold {...}`` or ``!WholeBodyQp``.
ControllerConfig = typing.Union[PostureHold, WholeBodyQp]


#: Default push point on the torso, in the torso frame (origin on the waist
#: pitch axis, x forward, z up; m): the middle of the back at chest height.
#: The torso is a 0.22 x 0.34 x 0.42 m box centred 0.16 m above the waist
#: pitch axis (models/thor/make_thor_urdf.py), so its back face is at
#: x = -0.11 and it spans z = -0.05 ... 0.37; the shoulder axes are at
#: z = 0.44.  Chest height: z = 0.30, 0.14 m below the shoulders (about
#: the sternum of a 1.8 m body), 0.14 m above the box centre.  Fig. 3.6
#: pushes THOR on the back.
TORSO_PUSH_POINT_M = (-0.11, 0.0, 0.30)
#: A push point must lie within this distance of its body's origin (m).
PUSH_POINT_MAX_M = 1.0


@dc.dataclass
class Push:
    """A push: a constant world-frame force at a point of a body.

    Attributes:
        body: body name (default the torso).
        time_s: start time (s).
        duration_s: duration (s).
        force_n: force [x, y, z] in world axes (x forward, y left) (N).
        point_m: application point [x, y, z] in the body frame (m), within
            1 m of the body origin.  Unset: on the torso the middle of its
            back at chest height, [-0.11, 0, 0.30] (the torso frame's origin
            is on the waist pitch axis, ~12 cm above the CoM; Fig. 3.6
            pushes THOR on the back); on any other body its origin.
    """
    body: str = "torso"
    time_s: float = 1.0
    duration_s: float = 0.1
    force_n: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    point_m: Optional[list[float]] = None


def push_point(push: Push) -> tuple:
    """The push's application point in the body frame (m): ``point_m``, or
    its default (see :class:`Push`)."""
    if push.point_m is not None:
        return tuple(float(x) for x in push.point_m)
    return TORSO_PUSH_POINT_M if push.body == "torso" else (0.0, 0.0, 0.0)


def validate_push(push: Push) -> None:
    """ThorInputError naming the ``push.`` key."""
    _nonnegative("push.time_s", push.time_s)
    _nonnegative("push.duration_s", push.duration_s)
    if len(push.force_n) != 3:
        raise ThorInputError("push.force_n must be [x, y, z]")
    if push.point_m is not None:
        p = push.point_m
        if len(p) != 3 or not all(isinstance(x, (int, float))
                                  and math.isfinite(x) for x in p):
            raise ThorInputError("push.point_m must be [x, y, z], finite "
                                 f"(m), got {p!r}")
        if math.sqrt(sum(x * x for x in p)) > PUSH_POINT_MAX_M:
            raise ThorInputError(
                f"push.point_m must lie within {PUSH_POINT_MAX_M:g} m of "
                f"the body origin, got {p!r}")


@dc.dataclass
class VisualizationConfig:
    """Meshcat recording.

    Attributes:
        publish_period_s: visualizer publish period (s) (1/32: exact in
            binary, cf. drake#15021).
        show_contact_forces: draw contact forces.
    """
    publish_period_s: float = 1.0 / 32.0
    show_contact_forces: bool = True


@dc.dataclass
class MetricsConfig:
    """Run metrics (every metric is defined in docs/metrics.md).

    THOR has fallen (``fell``) at the first sample where any of the fall
    criteria holds: a THOR body other than a sole touches the world, the
    pelvis is outside [``fall_pelvis_height_min_m``,
    ``fall_pelvis_height_max_m``] above the terrain under it, the torso
    tilts more than ``fall_torso_tilt_rad`` from vertical, or, after the
    first touchdown, no sole touches anything for more than
    ``fall_airborne_s``.

    Attributes:
        fall_pelvis_height_min_m: lowest pelvis height above the terrain
            under it (m); 0.5 m is well below the nominal crouch's 0.78 m
            and above a kneeling THOR.
        fall_pelvis_height_max_m: highest pelvis height above the terrain
            under it (m); 1.2 m is above THOR's straight-legged stand
            (about 0.95 m) plus a 0.2 m hop.
        fall_torso_tilt_rad: largest angle between the torso's z axis and
            the vertical (rad); 45 deg, beyond any posture the stand and
            push-recovery behaviours command.
        fall_airborne_s: longest time with neither sole in contact (s),
            counted after the first touchdown; 0.2 s is longer than any
            bounce of a drop onto the ground.  At least
            ``sample_period_s``.
        sample_period_s: metrics sampling period (s); 10 ms resolves the
            fall criteria and the 150 Hz controller's steady state.
        settle_time_s: metrics that describe steady state use the samples
            from this time on, the others (landing) the samples before
            (s).  A run must be longer than this by one sample period, or
            have duration 0 (build only: steady-state metrics null).
    """
    fall_pelvis_height_min_m: float = 0.5
    fall_pelvis_height_max_m: float = 1.2
    fall_torso_tilt_rad: float = math.pi / 4
    fall_airborne_s: float = 0.2
    sample_period_s: float = 0.01
    settle_time_s: float = 1.0


@dc.dataclass
class Scenario:
    """One runnable diagram.

    Attributes:
        random_seed: seeds every random element (sensor noise, gravel).
        simulation_duration: simulated time (s).
        plant: MultibodyPlant settings.
        terrain: the ground (a tagged union, e.g. ``!Grass {}``).
        initial: THOR's initial state.
        actuation: how joint setpoints become torques.
        sensors: sensor models.
        controller: the high-level controller.
        push: an optional push.
        visualization: Meshcat recording options.
        metrics: metrics options.
    """
    random_seed: int = 0
    simulation_duration: float = 5.0
    plant: PlantSettings = dc.field(default_factory=PlantSettings)
    terrain: TerrainConfig = dc.field(default_factory=Cement)
    initial: InitialState = dc.field(default_factory=InitialState)
    actuation: ActuationConfig = dc.field(default_factory=IdealActuation)
    sensors: SensorConfig = dc.field(default_factory=SensorConfig)
    controller: ControllerConfig = dc.field(default_factory=PostureHold)
    push: Optional[Push] = None
    visualization: VisualizationConfig = dc.field(
        default_factory=VisualizationConfig)
    metrics: MetricsConfig = dc.field(default_factory=MetricsConfig)


def _positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value)
            and value > 0):
        raise ThorInputError(f"{name} must be positive, got {value!r}")


def _nonnegative(name, value):
    if not (math.isfinite(value) and value >= 0):
        raise ThorInputError(f"{name} must be >= 0, got {value!r}")


def validate(s: Scenario) -> Scenario:
    """Range checks that the type checker cannot express."""
    _nonnegative("simulation_duration", s.simulation_duration)
    _positive("plant.time_step", s.plant.time_step)
    if s.plant.contact_model not in ("point", "hydroelastic_with_fallback",
                                     "hydroelastic"):
        raise ThorInputError(
            "plant.contact_model must be 'point', 'hydroelastic' or "
            f"'hydroelastic_with_fallback', got {s.plant.contact_model!r}")
    if s.plant.discrete_contact_approximation not in ("sap", "lagged",
                                                      "similar"):
        raise ThorInputError(
            "plant.discrete_contact_approximation must be 'sap', 'lagged' "
            f"or 'similar', got {s.plant.discrete_contact_approximation!r}")
    validate_terrain(s.terrain)
    _nonnegative("initial.drop_height_m", s.initial.drop_height_m)
    if len(s.initial.xy_m) != 2:
        raise ThorInputError("initial.xy_m must be [x, y]")
    if isinstance(s.actuation, SeaActuation):
        s.actuation.validate()
        sea_period = 1.0 / s.actuation.sea.rate_hz
        if abs(s.plant.time_step - sea_period) > 1e-12:
            raise ThorInputError(
                f"plant.time_step must equal the SEA period ({sea_period:g} "
                f"s at actuation.sea.rate_hz {s.actuation.sea.rate_hz:g}) "
                f"with !SeaActuation, got {s.plant.time_step:g}: a plant "
                "slower than the SEA bank pumps energy into the stiff ankle "
                "modes (docs/sea.md)")
    _positive("actuation.bus_rate_hz", s.actuation.bus_rate_hz)
    period = 1.0 / s.actuation.bus_rate_hz
    ratio = period / s.plant.time_step
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ThorInputError(
            "actuation.bus_rate_hz must give a period that is a whole "
            f"multiple of plant.time_step ({period} s vs "
            f"{s.plant.time_step} s)")
    _positive("sensors.rate_hz", s.sensors.rate_hz)
    _positive("sensors.joint_velocity_filter_hz",
              s.sensors.joint_velocity_filter_hz)
    if not 2 <= s.sensors.encoder_bits <= 32:
        raise ThorInputError("sensors.encoder_bits must be in [2, 32], got "
                             f"{s.sensors.encoder_bits}")
    for name in ("ahrs_orientation_noise_rad", "ahrs_gyro_noise_rad_s",
                 "ft_force_noise_n", "ft_torque_noise_nm"):
        _nonnegative(f"sensors.{name}", getattr(s.sensors, name))
    if isinstance(s.controller, WholeBodyQp):
        from thor_drake.control.stand import validate_stand
        from thor_drake.control.wbc import validate_config

        validate_config(s.controller)
        validate_stand(s.controller.stand)
    if isinstance(s.controller, PostureHold):
        for f in dc.fields(JointGains):
            _nonnegative(f"controller.gains.{f.name}",
                         getattr(s.controller.gains, f.name))
    if s.push is not None:
        validate_push(s.push)
    _positive("visualization.publish_period_s",
              s.visualization.publish_period_s)
    _validate_metrics(s.metrics)
    return s


def _validate_metrics(m: MetricsConfig) -> None:
    _positive("metrics.sample_period_s", m.sample_period_s)
    _nonnegative("metrics.settle_time_s", m.settle_time_s)
    _nonnegative("metrics.fall_pelvis_height_min_m",
                 m.fall_pelvis_height_min_m)
    _positive("metrics.fall_pelvis_height_max_m", m.fall_pelvis_height_max_m)
    if not m.fall_pelvis_height_max_m > m.fall_pelvis_height_min_m:
        raise ThorInputError(
            "metrics.fall_pelvis_height_max_m must be greater than "
            f"metrics.fall_pelvis_height_min_m, got "
            f"{m.fall_pelvis_height_max_m!r} <= "
            f"{m.fall_pelvis_height_min_m!r}")
    if not (math.isfinite(m.fall_torso_tilt_rad)
            and 0 < m.fall_torso_tilt_rad <= math.pi):
        raise ThorInputError("metrics.fall_torso_tilt_rad must be in "
                             f"(0, pi], got {m.fall_torso_tilt_rad!r}")
    _positive("metrics.fall_airborne_s", m.fall_airborne_s)
    if m.fall_airborne_s < m.sample_period_s:
        raise ThorInputError(
            f"metrics.fall_airborne_s ({m.fall_airborne_s!r} s) must be at "
            "least metrics.sample_period_s "
            f"({m.sample_period_s!r} s): the samples cannot resolve it")


def load_scenario(filename=None, *, text=None, overrides=()) -> Scenario:
    """Loads a scenario file (or YAML text), applies overrides, validates.

    Args:
        filename: path of a scenario YAML file.
        text: YAML text instead of a file.
        overrides: ``"dotted.key=value"`` strings (the CLI's ``--set``).

    Raises:
        ThorInputError: naming the file, key or value at fault.
    """
    if (filename is None) == (text is None):
        raise ValueError("give exactly one of filename and text")
    source = str(filename) if filename is not None else "<scenario text>"
    if filename is not None:
        text = read_text(filename)
    scenario = load_typed(Scenario, text=text, source=source)
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep:
            raise ThorInputError(
                f"--set expects dotted.key=value, got {item!r}")
        apply_override(scenario, key.strip(), value.strip())
    return validate(scenario)


def save_scenario(scenario: Scenario) -> str:
    """The scenario as YAML text (Drake's yaml_dump_typed)."""
    from pydrake.common.yaml import yaml_dump_typed

    return yaml_dump_typed(scenario)
