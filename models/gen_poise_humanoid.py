#!/usr/bin/env python3
"""Generates models/poise_humanoid.urdf, the default robot of Poise.

Why: Poise needs a robot it can build and test against without third-party assets. This is a
small (~84 cm, ~3.7 kg) 27-DoF humanoid modelled on the robot of "DRL for dynamically stable IK":
6-DoF legs, a 5-DoF vertebral column, 4-DoF arms and a 2-DoF head.

Conventions: every link frame at the zero pose has x forward, y left, z up; every joint origin has
rpy = 0, so the zero pose stands straight with the arms hanging. Axes are +x, +y or +z, so positive
pitch (+y) turns +z toward +x: the knee flexes positive (0..2.3), the hip, shoulder and elbow flex
negative (elbow -2.4..0 brings the hand forward). Each link's CoM is the centre of its single
primitive (box or cylinder along z), whose solid-body inertia is written; the same primitive is
its visual and collision shape. Output is deterministic: run `python3 gen_poise_humanoid.py`.
"""
import os

SOLE_TO_ANKLE = 0.04  # ankle axis above the sole bottom
FOOT = (0.14, 0.07, 0.02)  # length (x), width (y), thickness (z)
FOOT_FWD = 0.015  # sole centre ahead of the ankle axis

links = []  # (name, mass, shape, dims, centre, material); shape: box (sx,sy,sz) | cyl (radius, length)
joints = []  # (name, parent, child, xyz, axis, lower, upper, effort)


def link(name, mass, shape, dims, centre=(0, 0, 0), material="grey"):
    links.append((name, mass, shape, dims, centre, material))


def joint(name, parent, child, xyz, axis, lower, upper, effort):
    joints.append((name, parent, child, xyz, axis, lower, upper, effort))


def mirror(lim, left):  # roll/yaw limits given for the right side; the left side mirrors them
    return (-lim[1], -lim[0]) if left else lim


link("pelvis", 0.40, "box", (0.08, 0.15, 0.07), material="dark")

for side, s in (("r", -1), ("l", 1)):
    left = s > 0
    p = side + "_"
    link(p + "hip_yaw_link", 0.06, "cyl", (0.02, 0.025), (0, 0, -0.0125))
    link(p + "hip_roll_link", 0.06, "box", (0.05, 0.04, 0.04))
    link(p + "thigh", 0.17, "cyl", (0.028, 0.16), (0, 0, -0.08), "light")
    link(p + "shin", 0.14, "cyl", (0.025, 0.16), (0, 0, -0.08), "light")
    link(p + "ankle_link", 0.04, "box", (0.04, 0.04, 0.03))
    link(p + "foot", 0.08, "box", FOOT, (FOOT_FWD, 0, -SOLE_TO_ANKLE + FOOT[2] / 2), "dark")
    joint(p + "hip_z", "pelvis", p + "hip_yaw_link", (0, s * 0.05, -0.035), "z", *mirror((-0.8, 0.4), left), 6)
    joint(p + "hip_x", p + "hip_yaw_link", p + "hip_roll_link", (0, 0, -0.025), "x", *mirror((-0.8, 0.3), left), 7)
    joint(p + "hip_y", p + "hip_roll_link", p + "thigh", (0, 0, 0), "y", -1.6, 0.5, 7)
    joint(p + "knee_y", p + "thigh", p + "shin", (0, 0, -0.16), "y", 0.0, 2.3, 7)
    joint(p + "ankle_y", p + "shin", p + "ankle_link", (0, 0, -0.16), "y", -0.8, 0.8, 6)
    joint(p + "ankle_x", p + "ankle_link", p + "foot", (0, 0, 0), "x", -0.4, 0.4, 6)

# Vertebral column: pelvis -> abs_motors -> abdomen -> spine -> bust_motors -> chest.
link("abs_motors", 0.12, "box", (0.05, 0.09, 0.03))
link("abdomen", 0.10, "box", (0.08, 0.11, 0.05), (0, 0, 0.025), "light")
link("spine", 0.15, "cyl", (0.03, 0.08), (0, 0, 0.04))
link("bust_motors", 0.15, "box", (0.05, 0.09, 0.03))
link("chest", 0.75, "box", (0.10, 0.15, 0.11), (0, 0, 0.055), "light")  # battery + computer
joint("abs_y", "pelvis", "abs_motors", (0, 0, 0.06), "y", -0.5, 0.9, 5)
joint("abs_x", "abs_motors", "abdomen", (0, 0, 0), "x", -0.5, 0.5, 5)
joint("abs_z", "abdomen", "spine", (0, 0, 0.05), "z", -1.0, 1.0, 5)
joint("bust_y", "spine", "bust_motors", (0, 0, 0.08), "y", -0.3, 0.6, 5)
joint("bust_x", "bust_motors", "chest", (0, 0, 0), "x", -0.4, 0.4, 5)

for side, s in (("r", -1), ("l", 1)):
    left = s > 0
    p = side + "_"
    link(p + "shoulder", 0.02, "box", (0.04, 0.025, 0.04), (0, s * 0.0125, 0))
    link(p + "shoulder_motor", 0.08, "box", (0.035, 0.035, 0.04), material="dark")
    link(p + "upper_arm", 0.14, "cyl", (0.02, 0.12), (0, 0, -0.06), "light")
    link(p + "forearm", 0.09, "cyl", (0.018, 0.15), (0, 0, -0.075), "light")  # hand tip at z = -0.15
    joint(p + "shoulder_y", "chest", p + "shoulder", (0, s * 0.085, 0.10), "y", -3.0, 1.0, 3)
    joint(p + "shoulder_x", p + "shoulder", p + "shoulder_motor", (0, s * 0.025, 0), "x", *mirror((-1.6, 0.15), left), 3)
    joint(p + "arm_z", p + "shoulder_motor", p + "upper_arm", (0, 0, 0), "z", -1.6, 1.6, 3)
    joint(p + "elbow_y", p + "upper_arm", p + "forearm", (0, 0, -0.12), "y", -2.4, 0.0, 3)

link("neck", 0.03, "cyl", (0.015, 0.03), (0, 0, 0.015))
link("head", 0.27, "box", (0.09, 0.09, 0.09), (0, 0, 0.045), "dark")  # top of head 0.84 above the sole
joint("head_z", "chest", "neck", (0, 0, 0.11), "z", -1.5, 1.5, 2)
joint("head_y", "neck", "head", (0, 0, 0.03), "y", -0.5, 0.5, 2)


def f(*v):
    return " ".join("%.6g" % (x + 0.0) for x in v)  # + 0.0 turns -0 into 0


def inertia(mass, shape, dims):
    if shape == "box":
        x, y, z = dims
        return (mass * (y * y + z * z) / 12, mass * (x * x + z * z) / 12, mass * (x * x + y * y) / 12)
    r, h = dims
    side = mass * (3 * r * r + h * h) / 12
    return (side, side, mass * r * r / 2)


def geometry(shape, dims):
    if shape == "box":
        return '<box size="%s"/>' % f(*dims)
    return '<cylinder radius="%s" length="%s"/>' % tuple(f(*dims).split())


def urdf():
    colours = {"dark": "0.25 0.25 0.3 1", "grey": "0.55 0.55 0.6 1", "light": "0.85 0.85 0.88 1"}
    out = ['<?xml version="1.0"?>', "<!-- Generated by gen_poise_humanoid.py; do not edit by hand. -->",
           '<robot name="poise_humanoid">']
    out += ['  <material name="%s"><color rgba="%s"/></material>' % kv for kv in colours.items()]
    for name, mass, shape, dims, c, mat in links:
        ixx, iyy, izz = inertia(mass, shape, dims)
        org = '<origin xyz="%s" rpy="0 0 0"/>' % f(*c)
        out += ['  <link name="%s">' % name,
                "    <inertial>%s<mass value=\"%s\"/>" % (org, f(mass)) +
                '<inertia ixx="%s" ixy="0" ixz="0" iyy="%s" iyz="0" izz="%s"/></inertial>' % tuple(f(ixx, iyy, izz).split()),
                '    <visual>%s<geometry>%s</geometry><material name="%s"/></visual>' % (org, geometry(shape, dims), mat),
                "    <collision>%s<geometry>%s</geometry></collision>" % (org, geometry(shape, dims)),
                "  </link>"]
    axes = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}
    for name, parent, child, xyz, axis, lo, hi, effort in joints:
        out += ['  <joint name="%s" type="revolute">' % name,
                '    <parent link="%s"/><child link="%s"/>' % (parent, child),
                '    <origin xyz="%s" rpy="0 0 0"/><axis xyz="%s"/>' % (f(*xyz), axes[axis]),
                '    <limit lower="%s" upper="%s" effort="%s" velocity="7"/>' % tuple(f(lo, hi, effort).split()),
                "  </joint>"]
    return "\n".join(out + ["</robot>", ""])


if __name__ == "__main__":
    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "poise_humanoid.urdf")
    with open(path, "w") as fh:
        fh.write(urdf())
    print("wrote %s: %d links, %d joints" % (path, len(links), len(joints)))
