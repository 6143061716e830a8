# Poise robot config for the Unitree G1, 29-DoF version (URDF and its source: NOTICE.md beside
# this file). Frames (poise robot frames): pelvis x forward, y left, z up; the foot links keep
# those axes at the stance; at q = 0 the upper arms hang down and the forearms point forward.
# The action: the 3-DoF waist and both 7-DoF arms (17 joints). The URDF's collision geometry is
# meshes (not shipped) except two shoulder cylinders: the capsules below are fitted to the joint
# offsets. The sole follows the URDF's four foot contact spheres (0.18 x 0.07 m, 0.035 m below the
# ankle-roll axis).
name: unitree_g1
urdf: unitree_g1.urdf
base_foot: right
actuated_joints: [waist_yaw_joint, waist_roll_joint, waist_pitch_joint,
                  right_shoulder_pitch_joint, right_shoulder_roll_joint, right_shoulder_yaw_joint, right_elbow_joint,
                  right_wrist_roll_joint, right_wrist_pitch_joint, right_wrist_yaw_joint,
                  left_shoulder_pitch_joint, left_shoulder_roll_joint, left_shoulder_yaw_joint, left_elbow_joint,
                  left_wrist_roll_joint, left_wrist_pitch_joint, left_wrist_yaw_joint]
stance: {}
nominal: {}
end_effectors:
  right: {link: right_rubber_hand, tip: [0, 0, 0]}
  left:  {link: left_rubber_hand, tip: [0, 0, 0]}
feet:
  right: {link: right_ankle_roll_link, sole_center: [0.035, 0, -0.035], forward: [1, 0, 0], up: [0, 0, 1], length: 0.18, width: 0.07}
  left:  {link: left_ankle_roll_link, sole_center: [0.035, 0, -0.035], forward: [1, 0, 0], up: [0, 0, 1], length: 0.18, width: 0.07}
collision:
  capsules:
    - {link: pelvis, a: [0, -0.05, -0.04], b: [0, 0.05, -0.04], radius: 0.05}
    - {link: torso_link, a: [0, 0, 0.10], b: [0, 0, 0.28], radius: 0.07}
    - {link: head_link, a: [0, 0, 0.44], b: [0, 0, 0.50], radius: 0.07}
    - {link: right_shoulder_roll_link, a: [0, -0.006, -0.02], b: [0, -0.006, -0.10], radius: 0.035}
    - {link: left_shoulder_roll_link, a: [0, 0.006, -0.02], b: [0, 0.006, -0.10], radius: 0.035}
    - {link: right_shoulder_yaw_link, a: [0, 0, 0], b: [0.0158, 0, -0.08], radius: 0.03}
    - {link: left_shoulder_yaw_link, a: [0, 0, 0], b: [0.0158, 0, -0.08], radius: 0.03}
    - {link: right_elbow_link, a: [0.02, 0, -0.005], b: [0.10, 0, -0.01], radius: 0.03}
    - {link: left_elbow_link, a: [0.02, 0, -0.005], b: [0.10, 0, -0.01], radius: 0.03}
    - {link: right_rubber_hand, a: [-0.03, 0, 0], b: [0.02, 0, 0], radius: 0.025}
    - {link: left_rubber_hand, a: [-0.03, 0, 0], b: [0.02, 0, 0], radius: 0.025}
    - {link: right_hip_yaw_link, a: [0, 0, -0.02], b: [-0.07, 0, -0.16], radius: 0.05}
    - {link: left_hip_yaw_link, a: [0, 0, -0.02], b: [-0.07, 0, -0.16], radius: 0.05}
    - {link: right_knee_link, a: [0, 0, -0.03], b: [0, 0, -0.27], radius: 0.04}
    - {link: left_knee_link, a: [0, 0, -0.03], b: [0, 0, -0.27], radius: 0.04}
    - {link: right_ankle_roll_link, a: [-0.04, 0, -0.02], b: [0.11, 0, -0.02], radius: 0.02}
    - {link: left_ankle_roll_link, a: [-0.04, 0, -0.02], b: [0.11, 0, -0.02], radius: 0.02}
  ignore_pairs: []
