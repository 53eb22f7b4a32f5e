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
from pathlib import Path
from typing import Optional, Union

from thor_drake.actuation.sea_chain import SeaActuation
from thor_drake.errors import ThorInputError
from thor_drake.schema import check_seed, load_typed, read_text, short
from thor_drake.world.terrain import (CONTACT_MODELS, Cement, SoleContact,
                                      TerrainConfig, validate_sole_contact,
                                      validate_terrain)


@dc.dataclass
class PlantSettings:
    """The MultibodyPlant.

    Attributes:
        time_step: plant step (s); discrete SAP.  1 ms (1/1024 would be
            exact in binary, but 1 ms keeps the 500 Hz bus a whole multiple).
            At least 0.1 ms (``MIN_PLANT_TIME_STEP_S``).
        contact_model: "point" (each sole touches through four corner
            spheres, 1 cm radius, and nothing in between; fastest) or
            "hydroelastic_with_fallback" (each sole is a compliant
            pressure patch, ``sole``, against rigid- or compliant-
            hydroelastic terrain, so a sole on an edge or a stone touches
            where it really overlaps; the robot's other collision spheres
            keep point contact).  Drake's strict "hydroelastic" is not
            accepted: those other spheres have no hydroelastic shape.
        discrete_contact_approximation: "sap", "lagged" or "similar".
            SAP (default) uses the materials' ``relaxation_time`` and no
            Hunt-Crossley dissipation; it is the fastest here and rests
            without rattling with either contact model (docs/terrain.md).
        sole: the sole pad's hydroelastic material (used with
            "hydroelastic_with_fallback" only).
    """
    time_step: float = 0.001
    contact_model: str = "point"
    discrete_contact_approximation: str = "sap"
    sole: SoleContact = dc.field(default_factory=SoleContact)


@dc.dataclass
class InitialState:
    """Where THOR starts.

    Attributes:
        crouch_rad: hip/knee/ankle pitch crouch angle of the nominal posture
            (knee at twice this); the default stands the CoM at 0.80 m.
            In [0, 0.95] rad: beyond, the ankle pitch leaves its -0.96 rad
            limit.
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
    """Station sensor models (noise is seeded by ``Scenario.random_seed``;
    every noise RMS must be >= 0).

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
        noise_scale: multiplies every sensor noise RMS above and, under
            ``!SeaActuation``, the load cells' (``sea.load_cell_noise_rms``)
            [-]: one key for the noise axis of a campaign (1: the values
            as given; 0: noise-free, as ``noise: false``).
        rate_hz: sensor sampling rate (the 500 Hz bus, Sec. 2.3.2); its
            period must be at least ``plant.time_step`` (see "Rates" below).
        dropout_probability: probability that a sensor frame is lost, in
            [0, 1) [-]: each tick, each of four groups (the joint encoders
            with the joint torque estimates, the AHRS, the left and the
            right foot F/T) is lost on its own draw, and the group's
            outputs hold the previous frame (what a missed frame looks like
            to the reader).  Counted in the ``sensor_frames_dropped``
            metric.  Seeded by ``random_seed`` through a uniform random
            source that exists only when this is > 0, so a run without
            dropouts draws the same noise as before the key existed.
    """
    noise: bool = True
    encoder_bits: int = 15
    joint_velocity_filter_hz: float = 50.0
    ahrs_orientation_noise_rad: float = 0.0087
    ahrs_gyro_noise_rad_s: float = 0.01
    ft_force_noise_n: float = 1.0
    ft_torque_noise_nm: float = 0.1
    noise_scale: float = 1.0
    rate_hz: float = 500.0
    dropout_probability: float = 0.0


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

    The plant check: no balance control, only stiff joints through the
    station's setpoint ports (zero feedforward).

    Attributes:
        gains: joint impedance gains.
    """
    gains: JointGains = dc.field(default_factory=JointGains)


from thor_drake.control.controller import WholeBodyQp  # noqa: E402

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
        time_s: start time (s).  With ``swing_step`` and
            ``swing_fraction`` set, replaced when the scenario is loaded
            by the time of that gait phase (the loaded scenario, its
            metrics and recording carry the resolved time).
        duration_s: duration (s).
        force_n: force [x, y, z] in world axes (x forward, y left) (N).
        point_m: application point [x, y, z] in the body frame (m), within
            1 m of the body origin.  Unset: on the torso the middle of its
            back at chest height, [-0.11, 0, 0.30] (the torso frame's origin
            is on the waist pitch axis, ~12 cm above the CoM; Fig. 3.6
            pushes THOR on the back); on any other body its origin.
        swing_step: push during the swing of this step of the walk plan
            (0-based index into its ``steps``); needs ``behavior: !Walk``
            and ``swing_fraction``.  Unset (the default): at ``time_s``.
        swing_fraction: where in that step's swing the push starts, in
            [0, 1]: the push starts at the step's planned lift-off plus
            this fraction of its planned single support
            (``duration_s - double_support_s``), in the walk's nominal
            schedule (``start_time_s``, then the steps back to back, every
            touchdown on time: ``thor_drake.control.step.planned_swing``).
            A late touchdown of an earlier step shifts the real swing, not
            the push.
    """
    body: str = "torso"
    time_s: float = 1.0
    duration_s: float = 0.1
    force_n: list[float] = dc.field(default_factory=lambda: [0.0, 0.0, 0.0])
    point_m: Optional[list[float]] = None
    swing_step: Optional[int] = None
    swing_fraction: Optional[float] = None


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


def resolve_push_phase(s: "Scenario") -> None:
    """Sets ``push.time_s`` from ``push.swing_step`` and
    ``push.swing_fraction`` (see :class:`Push`), if they are set.

    Raises:
        ThorInputError: one of the two without the other, no ``!Walk``
            behaviour, a step index outside the plan or a fraction
            outside [0, 1], naming the key.
    """
    p = s.push
    if p is None or (p.swing_step is None and p.swing_fraction is None):
        return
    if p.swing_step is None or p.swing_fraction is None:
        have, need = (("swing_step", "swing_fraction")
                      if p.swing_fraction is None
                      else ("swing_fraction", "swing_step"))
        raise ThorInputError(f"push.{have} needs push.{need}: set both "
                             "(a push at a phase of a step's swing) or "
                             "neither (a push at push.time_s)")
    from thor_drake.control.step import (Walk, load_walk_plan,
                                         planned_swing)

    behavior = getattr(s.controller, "behavior", None)
    if not isinstance(behavior, Walk):
        raise ThorInputError(
            "push.swing_step needs controller: !WholeBodyQp with behavior: "
            "!Walk (a walk plan whose step to push in); without one, set "
            "push.time_s")
    plan = load_walk_plan(behavior)
    n = len(plan.steps)
    if isinstance(p.swing_step, bool) or not isinstance(p.swing_step, int) \
            or not 0 <= p.swing_step < n:
        raise ThorInputError(
            f"push.swing_step must be a step index in [0, {n - 1}] (the "
            f"plan {plan.source} has {n} steps), got {short(p.swing_step)}")
    _within("push.swing_fraction", p.swing_fraction, 0.0, 1.0)
    lift, touchdown = planned_swing(behavior, plan, p.swing_step)
    p.time_s = float(lift + p.swing_fraction * (touchdown - lift))


@dc.dataclass
class VisualizationConfig:
    """Meshcat recording.

    Attributes:
        publish_period_s: visualizer publish period (s) (1/32: exact in
            binary, cf. drake#15021); at least 1/256 s.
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
        stop_after_fall_s: end the run this long (s) after THOR is seen
            fallen, instead of at the end of its duration; null (the
            default) runs the whole duration.  The check runs every
            0.25 s of simulated time (``metrics.FALL_CHECK_PERIOD_S``) on
            the plant state:
            the pelvis height and torso tilt criteria above (a brief
            non-foot contact, which a robot can recover from, does not
            stop a run; the metrics still report it as a fall).  For
            campaigns, where a fallen run's last seconds cost as much as a
            walk and change no outcome (``stopped_after_fall`` in the
            metrics).
    """
    fall_pelvis_height_min_m: float = 0.5
    fall_pelvis_height_max_m: float = 1.2
    fall_torso_tilt_rad: float = math.pi / 4
    fall_airborne_s: float = 0.2
    sample_period_s: float = 0.01
    settle_time_s: float = 1.0
    stop_after_fall_s: Optional[float] = None


@dc.dataclass
class Scenario:
    """One runnable diagram.

    Attributes:
        random_seed: seeds every random element (sensor noise, gravel);
            in [0, 2^32 - 1] (Drake's RandomGenerator keeps 32 bits).
        simulation_duration: simulated time (s); at most 600 s
            (``MAX_SIMULATION_DURATION_S``).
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


# ---------------------------------------------------------------------------
# Limits.  Every size that scales memory or run time is bounded, and checked
# before any work; the bounds are listed in docs/scenarios.md.
# ---------------------------------------------------------------------------
#: Longest simulated time (s) of a run: ten minutes, enough for walks of
#: several minutes.  THOR simulates at 1-3x real time on one core, so a run
#: at the bound takes 3-10 minutes of wall time.
MAX_SIMULATION_DURATION_S = 600.0
#: Shortest plant step (s): a tenth of the 1 ms default (the SEA scenarios
#: step at 0.5 ms).  The step count, and so the run time, grows as 1/step.
MIN_PLANT_TIME_STEP_S = 1e-4
#: Most samples per metrics logger (duration / metrics.sample_period_s):
#: 600 s at the 10 ms default is 60 000.  Each logger keeps every sample in
#: memory (the state logger 73 numbers per sample).
MAX_METRIC_SAMPLES = 100_000
#: Shortest Meshcat publish period (s): 1/256 s, faster than any display
#: (each published frame is kept in the recording).
MIN_PUBLISH_PERIOD_S = 1.0 / 256.0
#: Crouch range (rad): the knee bends by twice the crouch (limit 0 to
#: 2.27 rad) and the ankle pitches by minus the crouch (limit -0.96 rad), so
#: beyond 0.95 rad the posture leaves the joint limits.
MIN_CROUCH_RAD = 0.0
MAX_CROUCH_RAD = 0.95
#: Highest fall threshold (m): the pelvis stands 0.88 m above the soles
#: with straight legs (0.78 m in the nominal crouch), so a threshold at or
#: above it reports every run as a fall.
MAX_FALL_PELVIS_HEIGHT_M = 0.88
DISCRETE_CONTACT_APPROXIMATIONS = ("sap", "lagged", "similar")


def _number(name, value):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value):
        raise ThorInputError(f"{name} must be a finite number, got "
                             f"{short(value)}")


def _positive(name, value):
    _number(name, value)
    if not value > 0:
        raise ThorInputError(f"{name} must be positive, got {short(value)}")


def _nonnegative(name, value):
    _number(name, value)
    if not value >= 0:
        raise ThorInputError(f"{name} must be >= 0, got {short(value)}")


def _within(name, value, lo, hi, unit=""):
    _number(name, value)
    if not lo <= value <= hi:
        raise ThorInputError(f"{name} must be in [{lo:g}, {hi:g}]{unit}, "
                             f"got {short(value)}")


def _one_of(name, value, allowed):
    if value not in allowed:
        names = ", ".join(repr(a) for a in allowed)
        raise ThorInputError(f"{name} must be one of {names}, got "
                             f"{short(value)}")


def _rate_vs_plant(name, rate_hz, time_step):
    """A periodic system may not run faster than the plant steps."""
    _positive(name, rate_hz)
    if 1.0 / rate_hz < time_step * (1 - 1e-9):
        raise ThorInputError(
            f"{name} = {rate_hz:g} Hz gives a period shorter than "
            f"plant.time_step ({time_step:g} s): the plant state it reads "
            f"changes only every {time_step:g} s; lower {name} or "
            "plant.time_step")


def check_run_duration(s: "Scenario", duration, name="simulation_duration"):
    """A run of ``duration`` simulated seconds fits the limits.

    Args:
        s: the scenario (its metrics sampling is checked against the run).
        duration: simulated time (s).
        name: the key or flag that set ``duration``, for messages.

    Raises:
        ThorInputError: ``duration`` is negative, not finite or above
            :data:`MAX_SIMULATION_DURATION_S`, the metrics sample period is
            longer than the run, or the run would log more than
            :data:`MAX_METRIC_SAMPLES` samples.
    """
    _nonnegative(name, duration)
    if duration > MAX_SIMULATION_DURATION_S:
        raise ThorInputError(
            f"{name} must be <= {MAX_SIMULATION_DURATION_S:g} s (the "
            f"longest run), got {short(duration)}")
    period = s.metrics.sample_period_s
    _positive("metrics.sample_period_s", period)
    if duration > 0 and period > duration:
        raise ThorInputError(
            f"metrics.sample_period_s ({period:g} s) is longer than the run "
            f"({name} {duration:g} s)")
    if duration / period > MAX_METRIC_SAMPLES:
        raise ThorInputError(
            f"metrics.sample_period_s = {period:g} s gives "
            f"{duration / period:.0f} samples over {name} {duration:g} s; "
            f"at most {MAX_METRIC_SAMPLES} (raise the period)")


def validate(s: Scenario) -> Scenario:
    """Range checks that the type checker cannot express."""
    check_seed("random_seed", s.random_seed)
    _number("plant.time_step", s.plant.time_step)
    if not s.plant.time_step >= MIN_PLANT_TIME_STEP_S:
        raise ThorInputError(
            f"plant.time_step must be >= {MIN_PLANT_TIME_STEP_S:g} s, got "
            f"{short(s.plant.time_step)}")
    _one_of("plant.contact_model", s.plant.contact_model, CONTACT_MODELS)
    validate_sole_contact(s.plant.sole, "plant.sole")
    _one_of("plant.discrete_contact_approximation",
            s.plant.discrete_contact_approximation,
            DISCRETE_CONTACT_APPROXIMATIONS)
    check_run_duration(s, s.simulation_duration)
    validate_terrain(s.terrain, prefix="terrain")
    _within("initial.crouch_rad", s.initial.crouch_rad, MIN_CROUCH_RAD,
            MAX_CROUCH_RAD, " rad")
    _nonnegative("initial.drop_height_m", s.initial.drop_height_m)
    if len(s.initial.xy_m) != 2:
        raise ThorInputError("initial.xy_m must be [x, y], got "
                             f"{short(s.initial.xy_m)}")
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
    _rate_vs_plant("sensors.rate_hz", s.sensors.rate_hz, s.plant.time_step)
    _positive("sensors.joint_velocity_filter_hz",
              s.sensors.joint_velocity_filter_hz)
    if not 2 <= s.sensors.encoder_bits <= 32:
        raise ThorInputError("sensors.encoder_bits must be in [2, 32], got "
                             f"{s.sensors.encoder_bits}")
    for name in ("ahrs_orientation_noise_rad", "ahrs_gyro_noise_rad_s",
                 "ft_force_noise_n", "ft_torque_noise_nm", "noise_scale"):
        _nonnegative(f"sensors.{name}", getattr(s.sensors, name))
    p = s.sensors.dropout_probability
    if not (isinstance(p, (int, float)) and 0.0 <= p < 1.0):
        raise ThorInputError("sensors.dropout_probability must be in [0, 1),"
                             f" got {p}")
    if isinstance(s.controller, WholeBodyQp):
        from thor_drake.control.controller import validate_whole_body_qp

        validate_whole_body_qp(s.controller)
        _rate_vs_plant("controller.rate_hz", s.controller.rate_hz,
                       s.plant.time_step)
        est = s.controller.estimator
        _rate_vs_plant("controller.estimator.rate_hz", est.rate_hz,
                       s.plant.time_step)
        for name in ("joint_accel_std", "joint_velocity_std",
                     "base_accel_std", "base_velocity_std",
                     "attitude_filter_hz"):
            _nonnegative(f"controller.estimator.{name}", getattr(est, name))
        _number("controller.estimator.inject_nan_at_s", est.inject_nan_at_s)
    if isinstance(s.controller, PostureHold):
        for f in dc.fields(JointGains):
            _nonnegative(f"controller.gains.{f.name}",
                         getattr(s.controller.gains, f.name))
    if s.push is not None:
        validate_push(s.push)
        resolve_push_phase(s)
    _number("visualization.publish_period_s",
            s.visualization.publish_period_s)
    if not s.visualization.publish_period_s >= MIN_PUBLISH_PERIOD_S:
        raise ThorInputError(
            "visualization.publish_period_s must be >= "
            f"{MIN_PUBLISH_PERIOD_S:g} s (1/256), got "
            f"{short(s.visualization.publish_period_s)}")
    _validate_metrics(s.metrics)
    return s


def _validate_metrics(m: MetricsConfig) -> None:
    _positive("metrics.sample_period_s", m.sample_period_s)
    _nonnegative("metrics.settle_time_s", m.settle_time_s)
    _nonnegative("metrics.fall_pelvis_height_min_m",
                 m.fall_pelvis_height_min_m)
    _positive("metrics.fall_pelvis_height_max_m", m.fall_pelvis_height_max_m)
    if not m.fall_pelvis_height_min_m < MAX_FALL_PELVIS_HEIGHT_M:
        raise ThorInputError(
            "metrics.fall_pelvis_height_min_m must be below "
            f"{MAX_FALL_PELVIS_HEIGHT_M:g} m (the pelvis stands "
            f"{MAX_FALL_PELVIS_HEIGHT_M:g} m high with straight legs), got "
            f"{short(m.fall_pelvis_height_min_m)}")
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
    if m.stop_after_fall_s is not None:
        _nonnegative("metrics.stop_after_fall_s", m.stop_after_fall_s)
    _positive("metrics.fall_airborne_s", m.fall_airborne_s)
    if m.fall_airborne_s < m.sample_period_s:
        raise ThorInputError(
            f"metrics.fall_airborne_s ({m.fall_airborne_s!r} s) must be at "
            "least metrics.sample_period_s "
            f"({m.sample_period_s!r} s): the samples cannot resolve it")


def limits_markdown() -> str:
    """The "Rates" and "Limits" sections of docs/scenarios.md."""
    from thor_drake import schema
    from thor_drake.control import commands as control_commands
    from thor_drake.planning import commands as planning_commands
    from thor_drake.planning import footsteps
    from thor_drake.world import terrain

    rows = [
        ("simulated time of a run, a joint experiment or a push-sweep "
         "trial", f"<= {MAX_SIMULATION_DURATION_S:g} s",
         "scenario.MAX_SIMULATION_DURATION_S"),
        ("`plant.time_step`", f">= {MIN_PLANT_TIME_STEP_S:g} s",
         "scenario.MIN_PLANT_TIME_STEP_S"),
        ("metrics samples (run time / `metrics.sample_period_s`); the "
         "period may not exceed the run", f"<= {MAX_METRIC_SAMPLES}",
         "scenario.MAX_METRIC_SAMPLES"),
        ("`visualization.publish_period_s`", ">= 1/256 s",
         "scenario.MIN_PUBLISH_PERIOD_S"),
        ("`initial.crouch_rad`", f"[{MIN_CROUCH_RAD:g}, {MAX_CROUCH_RAD:g}]"
         " rad", "scenario.MAX_CROUCH_RAD"),
        ("`metrics.fall_pelvis_height_min_m`",
         f"[0, {MAX_FALL_PELVIS_HEIGHT_M:g}) m",
         "scenario.MAX_FALL_PELVIS_HEIGHT_M"),
        ("`random_seed`, `--seed`", "[0, 2^32 - 1]",
         "schema.MAX_RANDOM_SEED"),
        ("gravel stones (`num_pieces`)", f"<= {terrain.MAX_GRAVEL_PIECES}",
         "terrain.MAX_GRAVEL_PIECES"),
        ("gravel stone edge (`piece_size_max`)",
         f"<= {terrain.MAX_GRAVEL_PIECE_SIZE_M:g} m",
         "terrain.MAX_GRAVEL_PIECE_SIZE_M"),
        ("cinder blocks, steps", f"<= {terrain.MAX_TERRAIN_ITEMS} each",
         "terrain.MAX_TERRAIN_ITEMS"),
        ("footstep plan duration (final double support included)",
         f"<= {footsteps.MAX_PLAN_DURATION_S:g} s",
         "footsteps.MAX_PLAN_DURATION_S"),
        ("footstep plan `dt_s`", f">= {footsteps.MIN_DT_S:g} s",
         "footsteps.MIN_DT_S"),
        ("footstep plan samples (duration / `dt_s`)",
         f"<= {footsteps.MAX_PLAN_SAMPLES}", "footsteps.MAX_PLAN_SAMPLES"),
        ("footstep plan steps", f"<= {footsteps.MAX_PLAN_STEPS}",
         "footsteps.MAX_PLAN_STEPS"),
        ("`dcm-plan --repeat`, `bench dcm --repeat`",
         f"[1, {planning_commands.MAX_REPEAT}]", "planning.commands."
         "MAX_REPEAT"),
        ("`bench wbc --ticks`",
         f"[10, {control_commands.MAX_BENCH_TICKS}]",
         "control.commands.MAX_BENCH_TICKS"),
        ("`push-sweep` runs (`--tolerance` >= `--max-impulse` / 2^11)",
         f"<= {control_commands.MAX_BISECTION_RUNS}",
         "control.commands.MAX_BISECTION_RUNS"),
        ("YAML nesting (scenario and plan files, `--set` values)",
         f"<= {schema.MAX_YAML_DEPTH} levels", "schema.MAX_YAML_DEPTH"),
        ("YAML values after alias expansion", f"<= {schema.MAX_YAML_NODES}",
         "schema.MAX_YAML_NODES"),
        ("YAML file size", f"<= {schema.MAX_YAML_BYTES} bytes",
         "schema.MAX_YAML_BYTES"),
    ]
    lines = [
        "## Rates", "",
        "Every periodic part runs at exact multiples of its own period: "
        "the plant steps every `plant.time_step`, the sensors every "
        "1/`sensors.rate_hz`, the controller every 1/`controller.rate_hz`, "
        "the estimator every 1/`controller.estimator.rate_hz`. Those three "
        "periods must be at least `plant.time_step` (a faster system would "
        "read the same plant state twice); the bus period "
        "(1/`actuation.bus_rate_hz`) must be a whole multiple of it. The "
        "others need not be: the plant state only changes at its steps, so "
        "a tick at time t reads the state produced by the latest plant step "
        "at or before t, with no interpolation. A plant step taken at "
        "n h produces the state for (n + 1) h, so a tick between two steps "
        "reads the state for the next step time, and a tick at a step time "
        "(all updates due at one time read the state from before any of "
        "them) reads the state for that time. 150 Hz on a 1 ms plant ticks "
        "at 0, 6.67, 13.33, 20 ms, ... and reads the plant states for 0, 7, "
        "14, 20 ms, ...: the tick period stays exactly 1/150 s, the state "
        "it sees is up to one plant step ahead of the tick time.", "",
        "## Limits", "",
        "Sizes that scale memory or run time are bounded, and checked "
        "before any work; values outside give a one-line error naming the "
        "key. The bounds are named constants in the code.", "",
        "| quantity | limit | constant |", "|---|---|---|"]
    lines += [f"| {a} | {b} | `{c}` |" for a, b, c in rows]
    return "\n".join(lines) + "\n"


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
    scenario = load_typed(Scenario, text=text, source=source,
                          overrides=overrides)
    # A footstep plan path is relative to the scenario file, or to the
    # current directory when it comes from the command line.
    from thor_drake.control.controller import resolve_plan_path

    target = "controller.behavior.plan"
    from_cli = any(target == k or target.startswith(k + ".")
                   for k in (item.partition("=")[0].strip()
                             for item in overrides))
    resolve_plan_path(scenario.controller,
                      "." if from_cli or filename is None
                      else Path(filename).parent)
    return validate(scenario)


def save_scenario(scenario: Scenario) -> str:
    """The scenario as YAML text (Drake's yaml_dump_typed)."""
    from pydrake.common.yaml import yaml_dump_typed

    return yaml_dump_typed(scenario)
