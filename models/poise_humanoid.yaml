# Poise robot config for the default robot (see gen_poise_humanoid.py; checked by check_urdf.py).
# Sign conventions (all axes +x/+y/+z): shoulder_y < 0 raises the arm forward, elbow_y < 0 flexes the
# elbow (hand forward, limits -2.4..0), shoulder_x is outward for r < 0 and l > 0.
name: poise_humanoid
urdf: poise_humanoid.urdf           # relative to this YAML file
base_foot: right                    # the base (world) frame sits at the centre of this foot's sole, z up, x forward
actuated_joints: [abs_y, abs_x, abs_z, bust_y, bust_x, r_shoulder_y, r_shoulder_x, r_arm_z, r_elbow_y, l_shoulder_y, l_shoulder_x, l_arm_z, l_elbow_y]
stance: {}                          # fixed values of non-actuated joints (rad); unlisted joints are 0 (standing straight)
nominal: {r_shoulder_y: -0.2, l_shoulder_y: -0.2, r_shoulder_x: -0.1, l_shoulder_x: 0.1, r_elbow_y: -0.4, l_elbow_y: -0.4}
joint_limits: {}                    # per-joint [lower, upper] overrides; empty for this robot
end_effectors:
  right: {link: r_forearm, tip: [0, 0, -0.15]}
  left:  {link: l_forearm, tip: [0, 0, -0.15]}
feet:
  right: {link: r_foot, sole_center: [0.015, 0, -0.04], forward: [1, 0, 0], up: [0, 0, 1], length: 0.14, width: 0.07}
  left:  {link: l_foot, sole_center: [0.015, 0, -0.04], forward: [1, 0, 0], up: [0, 0, 1], length: 0.14, width: 0.07}
collision:
  capsules:                         # a segment a-b in the link frame, with a radius (m); several per link allowed
    - {link: pelvis, a: [0, -0.035, 0], b: [0, 0.035, 0], radius: 0.04}
    - {link: abdomen, a: [0, -0.015, 0.025], b: [0, 0.015, 0.025], radius: 0.04}
    - {link: spine, a: [0, 0, 0.015], b: [0, 0, 0.065], radius: 0.035}
    - {link: chest, a: [0, -0.025, 0.055], b: [0, 0.025, 0.055], radius: 0.05}
    - {link: head, a: [0, 0, 0.04], b: [0, 0, 0.05], radius: 0.04}
    - {link: r_upper_arm, a: [0, 0, -0.035], b: [0, 0, -0.1], radius: 0.022}
    - {link: l_upper_arm, a: [0, 0, -0.035], b: [0, 0, -0.1], radius: 0.022}
    - {link: r_forearm, a: [0, 0, -0.02], b: [0, 0, -0.13], radius: 0.02}
    - {link: l_forearm, a: [0, 0, -0.02], b: [0, 0, -0.13], radius: 0.02}
    - {link: r_thigh, a: [0, 0, -0.02], b: [0, 0, -0.14], radius: 0.03}
    - {link: l_thigh, a: [0, 0, -0.02], b: [0, 0, -0.14], radius: 0.03}
    - {link: r_shin, a: [0, 0, -0.02], b: [0, 0, -0.135], radius: 0.027}
    - {link: l_shin, a: [0, 0, -0.02], b: [0, 0, -0.135], radius: 0.027}
    - {link: r_foot, a: [-0.035, -0.015, -0.02], b: [0.065, -0.015, -0.02], radius: 0.02}
    - {link: r_foot, a: [-0.035, 0.015, -0.02], b: [0.065, 0.015, -0.02], radius: 0.02}
    - {link: l_foot, a: [-0.035, -0.015, -0.02], b: [0.065, -0.015, -0.02], radius: 0.02}
    - {link: l_foot, a: [-0.035, 0.015, -0.02], b: [0.065, 0.015, -0.02], radius: 0.02}
  ignore_pairs:                     # pairs of links never checked (parent-child pairs are ignored automatically)
    - [chest, r_shoulder_motor]
    - [chest, l_shoulder_motor]
    - [pelvis, abdomen]
    - [spine, chest]
    - [pelvis, r_thigh]
    - [pelvis, l_thigh]
    - [r_shin, r_foot]
    - [l_shin, l_foot]
