"""Conventions shared by every layer (pure Python, no Drake import).

Controlled-joint order
    ``CONTROLLED_JOINTS`` is the one list used by every joint-space port of
    the station and the controller (30 joints: the controller model's actuated
    joints).  Legs first (left then right, hip to ankle), then waist, arms
    (left then right, shoulder to wrist) and head.  The four hand joints are
    actuated only in the 34-DOF simulation model (``HAND_JOINTS``) and are
    welded in the controller model.

Frames and mirroring
    World: x forward, y left, z up.  Every joint axis is expressed with the
    right-hand rule in its parent frame at q = 0 (hip yaw about +z, roll
    about +x, pitch about +y).  Table 2.1 gives the left leg's limits; the
    right leg uses the same axes, so its hip yaw, hip roll and ankle roll
    limits are mirrored: ``(lo, hi) -> (-hi, -lo)``.  Pitch joints are not
    mirrored.

Foot wrench
    ``foot_wrench_left/right`` is the spatial force exerted by the ground side
    on the foot, measured at the F/T sensor frame origin and expressed in the
    sole frame (axes aligned with the sole: x toe-ward, z up out of the
    sole).  Order [torque; force] (Drake's [angular; linear]).

Spatial vectors
    Everything uses Drake's [angular; linear] order, including centroidal
    momentum h = [k; l].  The dissertation writes momentum as [linear;
    angular]; code citing it converts explicitly.
"""

LEG_JOINT_SUFFIXES = (
    "hip_yaw", "hip_roll", "hip_pitch", "knee_pitch", "ankle_pitch",
    "ankle_roll")
ARM_JOINT_SUFFIXES = (
    "shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow_pitch",
    "wrist_yaw", "wrist_roll", "wrist_pitch")

LEFT_LEG_JOINTS = tuple(f"l_{s}" for s in LEG_JOINT_SUFFIXES)
RIGHT_LEG_JOINTS = tuple(f"r_{s}" for s in LEG_JOINT_SUFFIXES)
LEG_JOINTS = LEFT_LEG_JOINTS + RIGHT_LEG_JOINTS
WAIST_JOINTS = ("waist_yaw", "waist_pitch")
LEFT_ARM_JOINTS = tuple(f"l_{s}" for s in ARM_JOINT_SUFFIXES)
RIGHT_ARM_JOINTS = tuple(f"r_{s}" for s in ARM_JOINT_SUFFIXES)
ARM_JOINTS = LEFT_ARM_JOINTS + RIGHT_ARM_JOINTS
HEAD_JOINTS = ("neck_yaw", "neck_pitch")
HAND_JOINTS = ("l_hand_proximal", "l_hand_distal",
               "r_hand_proximal", "r_hand_distal")

#: The 30 controlled joints, in port order.
CONTROLLED_JOINTS = LEG_JOINTS + WAIST_JOINTS + ARM_JOINTS + HEAD_JOINTS
#: All 34 actuated joints of the simulation model.
ALL_ACTUATED_JOINTS = CONTROLLED_JOINTS + HAND_JOINTS
#: Upper-body joints (rotary servos, Sec. 3.6.1).
UPPER_BODY_JOINTS = WAIST_JOINTS + ARM_JOINTS + HEAD_JOINTS

NUM_CONTROLLED = len(CONTROLLED_JOINTS)   # 30
NUM_ACTUATED_SIM = len(ALL_ACTUATED_JOINTS)  # 34

#: The SEA-driven pairs.  Parallel pairs are universal joints driven by two
#: linear SEAs (Sec. 2.3.3); serial joints are driven by one SEA each
#: through a lever.
PARALLEL_PAIRS = {
    "l_hip": ("l_hip_yaw", "l_hip_roll"),
    "l_ankle": ("l_ankle_pitch", "l_ankle_roll"),
    "r_hip": ("r_hip_yaw", "r_hip_roll"),
    "r_ankle": ("r_ankle_pitch", "r_ankle_roll"),
}
SERIAL_JOINTS = ("l_hip_pitch", "l_knee_pitch", "r_hip_pitch",
                 "r_knee_pitch")
#: Joints mirrored between the legs (their limits flip sign and swap).
MIRRORED_SUFFIXES = ("hip_yaw", "hip_roll", "ankle_roll")

FEET = ("left", "right")
#: Body names.
PELVIS_BODY = "pelvis"
TORSO_BODY = "torso"
SOLE_BODIES = {"left": "l_sole", "right": "r_sole"}
#: Frame of the F/T sensor (a weld between ankle roll link and sole).
FT_WELD_JOINTS = {"left": "l_foot_ft", "right": "r_foot_ft"}
AHRS_FRAME = "pelvis_ahrs"


def index_of(joint_name: str) -> int:
    """Index of a controlled joint in the port order."""
    return CONTROLLED_JOINTS.index(joint_name)


def mirror_limits(lo: float, hi: float) -> tuple[float, float]:
    """Left-leg limits to right-leg limits for a mirrored joint."""
    return (-hi, -lo)
