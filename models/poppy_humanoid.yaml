# Poise robot config for the real Poppy Humanoid (poppy-project/poppy-humanoid; its URDF, unchanged,
# and licence in robots/poppy_humanoid/). Frames in that URDF: pelvis +x = robot's left, +y = back,
# +z = up; foot frames have +y up and +z forward; arm links point along +y.
# Arms-down rest pose: r_shoulder_y = -pi/2, l_shoulder_y = +pi/2, shoulder_x = +pi/2 (both sides).
name: poppy_humanoid
urdf: robots/poppy_humanoid/poppy_humanoid.urdf   # relative to this file; override with an absolute path
base_foot: right
actuated_joints: [abs_y, abs_x, abs_z, bust_y, bust_x,
                  r_shoulder_y, r_shoulder_x, r_arm_z, r_elbow_y,
                  l_shoulder_y, l_shoulder_x, l_arm_z, l_elbow_y]
stance: {}                          # legs and head straight (0)
nominal: {r_shoulder_y: -1.4, r_shoulder_x: 1.45, r_elbow_y: 0.5,
          l_shoulder_y: 1.4, l_shoulder_x: 1.45, l_elbow_y: -0.5}
joint_limits:
  # The file's shoulder_x limits allow the arm to swing 110 deg over the head and its left knee
  # only hyperextends (copied from motor software); these are the physical ranges.
  r_shoulder_x: [-1.2, 1.83]
  l_shoulder_x: [-1.2, 1.83]
  l_knee_y: [-2.3387, 0.0611]
end_effectors:
  right: {link: r_forearm, tip: [0, 0.18, 0]}    # the robot software's hand-tip convention
  left:  {link: l_forearm, tip: [0, 0.18, 0]}
feet:
  # Sole 0.144 x 0.049 m, 0.035 m below the ankle axis, centred under the foot's mass.
  right: {link: r_foot, sole_center: [0.0204, -0.035, 0.0268], forward: [0, 0, 1], up: [0, 1, 0], length: 0.144, width: 0.049}
  left:  {link: l_foot, sole_center: [-0.0204, -0.035, 0.0268], forward: [0, 0, 1], up: [0, 1, 0], length: 0.144, width: 0.049}
collision:
  capsules:
    - {link: pelvis, a: [-0.04, -0.005, 0.02], b: [0.04, -0.005, 0.02], radius: 0.035}
    - {link: spine, a: [0, 0.01, 0], b: [0, 0.06, 0], radius: 0.035}
    - {link: chest, a: [-0.035, 0.05, -0.01], b: [0.035, 0.05, -0.01], radius: 0.045}
    - {link: head, a: [0, 0.02, -0.01], b: [0, 0.06, -0.01], radius: 0.045}
    - {link: r_upper_arm, a: [0, 0.03, -0.005], b: [0, 0.10, -0.01], radius: 0.022}
    - {link: l_upper_arm, a: [0, 0.03, -0.005], b: [0, 0.10, -0.01], radius: 0.022}
    - {link: r_forearm, a: [0, 0.02, 0], b: [0, 0.16, 0], radius: 0.02}
    - {link: l_forearm, a: [0, 0.02, 0], b: [0, 0.16, 0], radius: 0.02}
    - {link: r_thigh, a: [0, -0.03, 0], b: [0, -0.15, 0], radius: 0.03}
    - {link: l_thigh, a: [0, -0.03, 0], b: [0, -0.15, 0], radius: 0.03}
    - {link: r_shin, a: [0, -0.03, 0], b: [0, -0.15, 0], radius: 0.027}
    - {link: l_shin, a: [0, -0.03, 0], b: [0, -0.15, 0], radius: 0.027}
    - {link: r_foot, a: [0.0204, -0.02, -0.03], b: [0.0204, -0.02, 0.08], radius: 0.02}
    - {link: l_foot, a: [-0.0204, -0.02, -0.03], b: [-0.0204, -0.02, 0.08], radius: 0.02}
  ignore_pairs:
    - [pelvis, spine]
    - [spine, chest]
    - [chest, head]
    - [pelvis, r_thigh]
    - [pelvis, l_thigh]
    - [r_shin, r_foot]
    - [l_shin, l_foot]
