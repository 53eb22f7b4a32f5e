#!/usr/bin/env python3
"""Generates ``thor.urdf``, the one source of every THOR plant variant.

The robot is described here as data (link masses, shapes, joint offsets,
axes, limits) and written out as URDF so that the committed model file is
plain text that any URDF tool can read.  ``models/README.md`` lists every
number and its source.  ``tests/test_model.py`` checks that the committed
file is what this script produces.

Usage:  python models/thor/make_thor_urdf.py [--out models/thor/thor.urdf]
"""

import argparse
import math
from pathlib import Path

DEG = math.pi / 180.0

# ---------------------------------------------------------------------------
# Geometry (metres).  World: x forward, y left, z up.  Zero configuration =
# straight legs, arms hanging down.
# ---------------------------------------------------------------------------
HIP_Y = 0.095            # lateral offset of the hip yaw axis from the pelvis
HIP_YAW_Z = -0.045       # hip yaw-roll universal joint centre below pelvis
HIP_PITCH_Z = -0.065     # hip pitch axis below the universal joint centre
THIGH = 0.35             # hip pitch -> knee
SHANK = 0.35             # knee -> ankle pitch-roll universal joint
FT_Z = -0.035            # F/T sensor frame below the ankle joint centre
SOLE_Z = -0.035          # sole bottom below the F/T frame
# Sole: 0.25 m x 0.14 m (assumption: Sec. 3.5.2 gives 8 contact points but
# no dimensions); the ankle sits 0.09 m in front of the heel.
SOLE_HEEL_X = -0.09
SOLE_TOE_X = 0.16
SOLE_HALF_WIDTH = 0.07
CONTACT_SPHERE_RADIUS = 0.01

WAIST_YAW_Z = 0.09       # waist yaw above the pelvis origin
WAIST_PITCH_Z = 0.05     # waist pitch above the waist yaw
SHOULDER_Z = 0.44        # shoulder above the waist pitch axis
SHOULDER_Y = 0.20
UPPER_ARM = 0.28
FOREARM = 0.25
NECK_Z = 0.49            # neck yaw above the waist pitch axis

# Masses (kg).  Total 60 kg (Sec. 2.3: 1.8 m, 60 kg); each leg 11.1 kg
# (Sec. 2.5.2).  The split inside each group is an assumption.
MASS = {
    "pelvis": 8.0,
    "waist_link": 1.0,
    "torso": 18.4,
    "neck_link": 0.3,
    "head": 1.7,
    # leg (sums to 11.1)
    "hip_yaw_link": 0.5,
    "hip_roll_link": 1.6,
    "thigh": 4.0,
    "shank": 3.0,
    "ankle_pitch_link": 0.3,
    "ankle_roll_link": 1.0,
    "sole": 0.7,
    # arm (sums to 4.2)
    "shoulder_pitch_link": 0.5,
    "shoulder_roll_link": 0.6,
    "upper_arm": 1.0,
    "forearm": 0.8,
    "wrist_yaw_link": 0.4,
    "wrist_roll_link": 0.3,
    "hand": 0.4,
    "hand_proximal_link": 0.1,
    "hand_distal_link": 0.1,
}

# Joint limits (rad) and effort limits (N m).
# Hip yaw/roll and ankle pitch/roll ranges: Table 2.1 (left leg).  Other
# ranges are human-like assumptions (models/README.md).
# Leg effort limits: the peak torque capacity of the actuation geometry
# (thor_drake/actuation/mechanisms.py, joint_effort_limits(): 2225 N per SEA,
# Table 2.2, through the parallel mechanisms fitted to Table 2.1 and the
# 0.09 m levers of the serial pitch joints), rounded to 1 N m.
# Upper-body limits: rotary servo assumptions.
LEG_LIMITS = {  # suffix: (lo_deg, hi_deg, effort_Nm, velocity_rad_s)
    "hip_yaw": (-20.0, 45.0, 115.0, 6.0),       # Table 2.1
    "hip_roll": (-30.0, 45.0, 175.0, 6.0),      # Table 2.1
    "hip_pitch": (-100.0, 30.0, 200.0, 6.0),
    "knee_pitch": (0.0, 130.0, 200.0, 6.0),
    "ankle_pitch": (-55.0, 35.0, 292.0, 6.0),   # Table 2.1
    "ankle_roll": (-30.0, 30.0, 210.0, 6.0),    # Table 2.1
}
MIRRORED = ("hip_yaw", "hip_roll", "ankle_roll")
ARM_LIMITS = {
    "shoulder_pitch": (-180.0, 90.0, 60.0, 6.0),
    "shoulder_roll": (-10.0, 150.0, 60.0, 6.0),
    "shoulder_yaw": (-120.0, 120.0, 40.0, 6.0),
    "elbow_pitch": (-140.0, 0.0, 40.0, 6.0),
    "wrist_yaw": (-160.0, 160.0, 15.0, 6.0),
    "wrist_roll": (-90.0, 90.0, 15.0, 6.0),
    "wrist_pitch": (-90.0, 90.0, 15.0, 6.0),
}
ARM_MIRRORED = ("shoulder_roll", "shoulder_yaw", "wrist_yaw", "wrist_roll")
OTHER_LIMITS = {
    "waist_yaw": (-90.0, 90.0, 150.0, 4.0),
    "waist_pitch": (-30.0, 60.0, 150.0, 4.0),
    "neck_yaw": (-90.0, 90.0, 10.0, 6.0),
    "neck_pitch": (-40.0, 60.0, 10.0, 6.0),
    "hand_proximal": (0.0, 90.0, 5.0, 4.0),
    "hand_distal": (0.0, 90.0, 5.0, 4.0),
}


# ---------------------------------------------------------------------------
# Shapes and inertia.  Each link's inertia is that of a solid of uniform
# density with the link's mass (so it is always physically valid).
# ---------------------------------------------------------------------------
def box_inertia(m, sx, sy, sz):
    return (m * (sy**2 + sz**2) / 12, m * (sx**2 + sz**2) / 12,
            m * (sx**2 + sy**2) / 12)


def cyl_inertia(m, r, length):  # axis along z
    ixx = m * (3 * r**2 + length**2) / 12
    return (ixx, ixx, m * r**2 / 2)


def sphere_inertia(m, r):
    i = 2 * m * r**2 / 5
    return (i, i, i)


class Link:
    def __init__(self, name, mass, shape, com=(0, 0, 0), color="0.7 0.7 0.7 1",
                 collision=None):
        self.name, self.mass, self.shape, self.com = name, mass, shape, com
        self.color = color
        self.collision = collision  # list of (xyz, geometry xml)

    def inertia(self):
        kind = self.shape[0]
        if kind == "box":
            return box_inertia(self.mass, *self.shape[1])
        if kind == "cylinder":
            return cyl_inertia(self.mass, *self.shape[1])
        return sphere_inertia(self.mass, self.shape[1][0])

    def geometry_xml(self):
        kind, dims = self.shape
        if kind == "box":
            return f'<box size="{dims[0]:g} {dims[1]:g} {dims[2]:g}"/>'
        if kind == "cylinder":
            return f'<cylinder radius="{dims[0]:g}" length="{dims[1]:g}"/>'
        return f'<sphere radius="{dims[0]:g}"/>'

    def xml(self):
        ixx, iyy, izz = self.inertia()
        c = " ".join(f"{v:g}" for v in self.com)
        out = [f'  <link name="{self.name}">',
               "    <inertial>",
               f'      <origin xyz="{c}" rpy="0 0 0"/>',
               f'      <mass value="{self.mass:g}"/>',
               f'      <inertia ixx="{ixx:.6g}" ixy="0" ixz="0" '
               f'iyy="{iyy:.6g}" iyz="0" izz="{izz:.6g}"/>',
               "    </inertial>",
               "    <visual>",
               f'      <origin xyz="{c}" rpy="0 0 0"/>',
               f"      <geometry>{self.geometry_xml()}</geometry>",
               f'      <material name="{self.name}_color">'
               f'<color rgba="{self.color}"/></material>',
               "    </visual>"]
        for i, (xyz, geom) in enumerate(self.collision or []):
            p = " ".join(f"{v:g}" for v in xyz)
            out += [f'    <collision name="{self.name}_collision_{i}">',
                    f'      <origin xyz="{p}" rpy="0 0 0"/>',
                    f"      <geometry>{geom}</geometry>",
                    "    </collision>"]
        out.append("  </link>")
        return "\n".join(out)


def joint_xml(name, parent, child, xyz, axis, limits=None, kind="revolute"):
    p = " ".join(f"{v:g}" for v in xyz)
    out = [f'  <joint name="{name}" type="{kind}">',
           f'    <parent link="{parent}"/>',
           f'    <child link="{child}"/>',
           f'    <origin xyz="{p}" rpy="0 0 0"/>']
    if kind == "revolute":
        lo, hi, effort, vel = limits
        out.append(f'    <axis xyz="{axis[0]} {axis[1]} {axis[2]}"/>')
        out.append(f'    <limit lower="{lo * DEG:.6f}" upper="{hi * DEG:.6f}" '
                   f'effort="{effort:g}" velocity="{vel:g}"/>')
    out.append("  </joint>")
    return "\n".join(out)


def transmission_xml(joint):
    return "\n".join([
        f'  <transmission name="{joint}_trans">',
        "    <type>transmission_interface/SimpleTransmission</type>",
        f'    <joint name="{joint}">'
        "<hardwareInterface>EffortJointInterface</hardwareInterface></joint>",
        f'    <actuator name="{joint}">'
        "<mechanicalReduction>1</mechanicalReduction></actuator>",
        "  </transmission>"])


def mirrored(limits, mirror):
    lo, hi, effort, vel = limits
    return (-hi, -lo, effort, vel) if mirror else limits


def sphere(r):
    return f'<sphere radius="{r:g}"/>'


def build():
    links, joints, actuated, frames = [], [], [], []
    dark, light, blue = "0.25 0.25 0.3 1", "0.75 0.75 0.78 1", "0.2 0.35 0.7 1"

    links.append(Link("pelvis", MASS["pelvis"], ("box", (0.18, 0.30, 0.14)),
                      com=(0, 0, 0.01), color=dark,
                      collision=[((0, 0, 0), sphere(0.12))]))
    frames.append(("pelvis_ahrs", "pelvis", (0.0, 0.0, 0.05)))

    # Waist and torso.
    links.append(Link("waist_link", MASS["waist_link"],
                      ("cylinder", (0.06, 0.06)), color=dark))
    joints.append(joint_xml("waist_yaw", "pelvis", "waist_link",
                            (0, 0, WAIST_YAW_Z), (0, 0, 1),
                            OTHER_LIMITS["waist_yaw"]))
    actuated.append("waist_yaw")
    links.append(Link("torso", MASS["torso"], ("box", (0.22, 0.34, 0.42)),
                      com=(0, 0, 0.16), color=light,
                      collision=[((0, 0, 0.2), sphere(0.17))]))
    joints.append(joint_xml("waist_pitch", "waist_link", "torso",
                            (0, 0, WAIST_PITCH_Z), (0, 1, 0),
                            OTHER_LIMITS["waist_pitch"]))
    actuated.append("waist_pitch")

    # Head.
    links.append(Link("neck_link", MASS["neck_link"],
                      ("cylinder", (0.03, 0.06)), com=(0, 0, 0.03),
                      color=dark))
    joints.append(joint_xml("neck_yaw", "torso", "neck_link",
                            (0, 0, NECK_Z), (0, 0, 1),
                            OTHER_LIMITS["neck_yaw"]))
    actuated.append("neck_yaw")
    links.append(Link("head", MASS["head"], ("box", (0.2, 0.16, 0.22)),
                      com=(0.01, 0, 0.11), color=blue,
                      collision=[((0.01, 0, 0.11), sphere(0.1))]))
    joints.append(joint_xml("neck_pitch", "neck_link", "head",
                            (0, 0, 0.06), (0, 1, 0),
                            OTHER_LIMITS["neck_pitch"]))
    actuated.append("neck_pitch")

    # Arms.
    for side, s in (("l", 1.0), ("r", -1.0)):
        def lim(name):
            return mirrored(ARM_LIMITS[name], side == "r" and
                            name in ARM_MIRRORED)
        chain = [
            # (joint, child link, offset from parent joint, axis, shape, com)
            ("shoulder_pitch", "shoulder_pitch_link",
             (0, s * SHOULDER_Y, SHOULDER_Z), (0, 1, 0),
             ("cylinder", (0.05, 0.08)), (0, 0, 0)),
            ("shoulder_roll", "shoulder_roll_link", (0, s * 0.06, 0),
             (1, 0, 0), ("box", (0.08, 0.08, 0.08)), (0, 0, 0)),
            ("shoulder_yaw", "upper_arm", (0, 0, -0.04), (0, 0, 1),
             ("cylinder", (0.045, UPPER_ARM - 0.04)),
             (0, 0, -(UPPER_ARM - 0.04) / 2)),
            ("elbow_pitch", "forearm", (0, 0, -(UPPER_ARM - 0.04)),
             (0, 1, 0), ("cylinder", (0.04, FOREARM - 0.06)),
             (0, 0, -(FOREARM - 0.06) / 2)),
            ("wrist_yaw", "wrist_yaw_link", (0, 0, -(FOREARM - 0.06)),
             (0, 0, 1), ("cylinder", (0.035, 0.04)), (0, 0, -0.02)),
            ("wrist_roll", "wrist_roll_link", (0, 0, -0.04), (1, 0, 0),
             ("box", (0.05, 0.05, 0.04)), (0, 0, 0)),
            ("wrist_pitch", "hand", (0, 0, -0.02), (0, 1, 0),
             ("box", (0.05, 0.09, 0.1)), (0, 0, -0.06)),
        ]
        parent = "torso"
        for jname, lname, xyz, axis, shape, com in chain:
            name = f"{side}_{lname}"
            coll = None
            if lname == "hand":
                coll = [((0, 0, -0.06), sphere(0.05))]
            if lname == "forearm":
                coll = [(com, sphere(0.045))]
            links.append(Link(name, MASS[lname], shape, com=com,
                              color=light if "arm" in lname else dark,
                              collision=coll))
            joints.append(joint_xml(f"{side}_{jname}", parent, name, xyz,
                                    axis, lim(jname)))
            actuated.append(f"{side}_{jname}")
            parent = name
        # Hand: 2 DOF (Sec. 2.3: "2 DOF hands").
        links.append(Link(f"{side}_hand_proximal_link",
                          MASS["hand_proximal_link"],
                          ("box", (0.02, 0.02, 0.05)), com=(0, 0, -0.025),
                          color=dark))
        joints.append(joint_xml(f"{side}_hand_proximal", f"{side}_hand",
                                f"{side}_hand_proximal_link",
                                (0.02, 0, -0.11), (0, 1, 0),
                                OTHER_LIMITS["hand_proximal"]))
        links.append(Link(f"{side}_hand_distal_link",
                          MASS["hand_distal_link"],
                          ("box", (0.02, 0.02, 0.05)), com=(0, 0, -0.025),
                          color=dark))
        joints.append(joint_xml(f"{side}_hand_distal",
                                f"{side}_hand_proximal_link",
                                f"{side}_hand_distal_link",
                                (0, 0, -0.05), (0, 1, 0),
                                OTHER_LIMITS["hand_distal"]))

    # Legs.
    for side, s in (("l", 1.0), ("r", -1.0)):
        def lim(name):
            return mirrored(LEG_LIMITS[name], side == "r" and
                            name in MIRRORED)
        sole_len = SOLE_TOE_X - SOLE_HEEL_X
        sole_cx = 0.5 * (SOLE_TOE_X + SOLE_HEEL_X)
        chain = [
            ("hip_yaw", "hip_yaw_link", (0, s * HIP_Y, HIP_YAW_Z), (0, 0, 1),
             ("cylinder", (0.05, 0.05)), (0, 0, 0), None),
            # The thigh and shank boxes span the SEAs mounted along them
            # (two per segment), which sets their inertia about the leg's
            # long axis (the hip yaw inertia).
            ("hip_roll", "hip_roll_link", (0, 0, 0), (1, 0, 0),
             ("box", (0.15, 0.15, 0.10)), (0, 0, -0.04), None),
            ("hip_pitch", "thigh", (0, 0, HIP_PITCH_Z), (0, 1, 0),
             ("box", (0.17, 0.17, THIGH)), (0, 0, -THIGH / 2),
             [((0, 0, -THIGH / 2), sphere(0.06))]),
            ("knee_pitch", "shank", (0, 0, -THIGH), (0, 1, 0),
             ("box", (0.14, 0.14, SHANK)), (0, 0, -SHANK / 2),
             [((0.0, 0, 0), sphere(0.06)),
              ((0, 0, -SHANK / 2), sphere(0.05))]),
            ("ankle_pitch", "ankle_pitch_link", (0, 0, -SHANK), (0, 1, 0),
             ("cylinder", (0.03, 0.05)), (0, 0, 0), None),
            ("ankle_roll", "ankle_roll_link", (0, 0, 0), (1, 0, 0),
             ("box", (0.08, 0.08, -FT_Z)), (0, 0, FT_Z / 2), None),
        ]
        parent = "pelvis"
        for jname, lname, xyz, axis, shape, com, coll in chain:
            name = f"{side}_{lname}"
            links.append(Link(name, MASS[lname], shape, com=com,
                              color=light if lname in ("thigh", "shank")
                              else dark, collision=coll))
            joints.append(joint_xml(f"{side}_{jname}", parent, name, xyz,
                                    axis, lim(jname)))
            actuated.append(f"{side}_{jname}")
            parent = name
        # F/T sensor: a weld between the ankle roll link and the sole body.
        # The weld's child frame (the sole body frame) sits at the sensor.
        corners = [(x, y, SOLE_Z + CONTACT_SPHERE_RADIUS)
                   for x in (SOLE_HEEL_X, SOLE_TOE_X)
                   for y in (-SOLE_HALF_WIDTH, SOLE_HALF_WIDTH)]
        links.append(Link(f"{side}_sole", MASS["sole"],
                          ("box", (sole_len, 2 * SOLE_HALF_WIDTH, -SOLE_Z)),
                          com=(sole_cx, 0, SOLE_Z / 2), color=blue,
                          collision=[(c, sphere(CONTACT_SPHERE_RADIUS))
                                     for c in corners]))
        joints.append(joint_xml(f"{side}_foot_ft", f"{side}_ankle_roll_link",
                                f"{side}_sole", (0, 0, FT_Z), None,
                                kind="fixed"))
        frames.append((f"{side}_ft_sensor", f"{side}_sole", (0, 0, 0)))
        frames.append((f"{side}_sole_frame", f"{side}_sole", (0, 0, SOLE_Z)))

    actuated += [f"{side}_hand_{k}" for side in "lr"
                 for k in ("proximal", "distal")]
    out = ['<?xml version="1.0"?>',
           "<!-- Generated by models/thor/make_thor_urdf.py; do not edit. -->",
           '<robot name="thor" xmlns:drake="http://drake.mit.edu">']
    out += [lk.xml() for lk in links]
    out += joints
    for name, link, xyz in frames:
        p = " ".join(f"{v:g}" for v in xyz)
        out.append(f'  <frame name="{name}" link="{link}" xyz="{p}" '
                   'rpy="0 0 0"/>')
    out += [transmission_xml(j) for j in actuated]
    out.append("</robot>")
    return "\n".join(out) + "\n"


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default=str(Path(__file__).with_name(
        "thor.urdf")))
    args = parser.parse_args()
    Path(args.out).write_text(build())


if __name__ == "__main__":
    main()
