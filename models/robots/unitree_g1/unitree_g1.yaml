# Poise robot config for the Unitree G1, 29-DoF version (URDF and its source: NOTICE.md beside
# this file). Made by `poise robot init --urdf unitree_g1.urdf --out unitree_g1.yaml`, unedited
# (docs/results/robot_init/unitree_g1.draft.yaml); `poise robot check` finds it clean.
# Frames: pelvis x forward, y left, z up; the foot links keep those axes at the stance; at q = 0
# the upper arms hang down and the forearms point forward. The action: the 3-DoF waist and both
# 7-DoF arms (17 joints). The sole is the URDF's four foot contact spheres (0.18 x 0.07 m).
name: unitree_g1
urdf: unitree_g1.urdf
base_foot: right
# The waist (joints both arms hang from) and the two arms, from the torso out.
actuated_joints: [waist_yaw_joint, waist_roll_joint, waist_pitch_joint, right_shoulder_pitch_joint, right_shoulder_roll_joint, right_shoulder_yaw_joint, right_elbow_joint, right_wrist_roll_joint, right_wrist_pitch_joint, right_wrist_yaw_joint, left_shoulder_pitch_joint, left_shoulder_roll_joint, left_shoulder_yaw_joint, left_elbow_joint, left_wrist_roll_joint, left_wrist_pitch_joint, left_wrist_yaw_joint]
stance: {}   # legs and the rest at 0 (moved into their limits where 0 is outside)
nominal: {}   # the URDF's zero pose; change it if the arms are out sideways
end_effectors:   # the arm chains' last links; tip at twice the link's centre of mass when it is off the origin, else the origin: measure it with frames
  right: {link: right_rubber_hand, tip: [0.1072, 0.005918, 0.004308]}
  left:  {link: left_rubber_hand, tip: [0.1072, -0.005918, 0.004308]}
feet:
  right: {link: right_ankle_roll_link, sole_center: [0.035, 0, -0.035], forward: [1, 0, 0], up: [0, 0, 1], length: 0.18, width: 0.07}   # sole from the foot's collision primitives
  left: {link: left_ankle_roll_link, sole_center: [0.035, 0, -0.035], forward: [1, 0, 0], up: [0, 0, 1], length: 0.18, width: 0.07}   # sole from the foot's collision primitives
collision:
  capsules:   # from each link's origin to its child joint; radius from a collision primitive, else a quarter of the length;
              # heavy links off the limbs (a head) from their inertia's solid box
    - {link: pelvis, a: [0, 0, -0.05114], b: [0, 0, -0.05114], radius: 0.05156}
    - {link: left_hip_pitch_link, a: [0, 0.013, -0.007616], b: [0, 0.039, -0.02285], radius: 0.01507}
    - {link: left_hip_roll_link, a: [0.00625, 0, -0.03103], b: [0.01875, 0, -0.09309], radius: 0.03165}
    - {link: left_hip_yaw_link, a: [-0.01957, 0.0005372, -0.04433], b: [-0.0587, 0.001612, -0.133], radius: 0.04846}
    - {link: left_knee_link, a: [0, 0, -0.075], b: [0, -7.083e-05, -0.225], radius: 0.075}
    - {link: left_ankle_roll_link, a: [0.00425, 0, -0.002634], b: [0.04876, 0, -0.03022], radius: 0.005}
    - {link: right_hip_pitch_link, a: [0, -0.013, -0.007616], b: [0, -0.039, -0.02285], radius: 0.01507}
    - {link: right_hip_roll_link, a: [0.00625, 0, -0.03103], b: [0.01875, 0, -0.09309], radius: 0.03165}
    - {link: right_hip_yaw_link, a: [-0.01957, -0.0005372, -0.04433], b: [-0.0587, -0.001612, -0.133], radius: 0.04846}
    - {link: right_knee_link, a: [0, 0, -0.075], b: [0, 7.083e-05, -0.225], radius: 0.075}
    - {link: right_ankle_roll_link, a: [0.00425, 0, -0.002634], b: [0.04876, 0, -0.03022], radius: 0.005}
    - {link: waist_yaw_link, a: [-0.001346, 0, 0.01494], b: [-0.002618, 0, 0.02906], radius: 0.015}
    - {link: torso_link, a: [0.0009891, 0, 0.06195], b: [0.002967, 0, 0.1858], radius: 0.06195}
    - {link: left_shoulder_pitch_link, a: [0, 0, 0], b: [0, 0.038, -0.01383], radius: 0.03}
    - {link: left_shoulder_roll_link, a: [0, 0.001811, -0.02995], b: [0, 0.004429, -0.07325], radius: 0.03}
    - {link: left_shoulder_yaw_link, a: [0.003946, 0, -0.02013], b: [0.01184, 0, -0.06039], radius: 0.02051}
    - {link: left_elbow_link, a: [0.025, 0.000472, -0.0025], b: [0.075, 0.001416, -0.0075], radius: 0.02513}
    - {link: left_wrist_pitch_link, a: [0.015, 0, 0], b: [0.031, 0, 0], radius: 0.015}
    - {link: left_wrist_yaw_link, a: [0.01496, 0.001082, 0], b: [0.02654, 0.001918, 0], radius: 0.015}
    - {link: left_rubber_hand, a: [0.02494, -0.001377, 0.001002], b: [0.08228, -0.004541, 0.003306], radius: 0.025}
    - {link: right_shoulder_pitch_link, a: [0, 0, 0], b: [0, -0.038, -0.01383], radius: 0.03}
    - {link: right_shoulder_roll_link, a: [0, -0.001811, -0.02995], b: [0, -0.004429, -0.07325], radius: 0.03}
    - {link: right_shoulder_yaw_link, a: [0.003946, 0, -0.02013], b: [0.01184, 0, -0.06039], radius: 0.02051}
    - {link: right_elbow_link, a: [0.025, -0.000472, -0.0025], b: [0.075, -0.001416, -0.0075], radius: 0.02513}
    - {link: right_wrist_pitch_link, a: [0.015, 0, 0], b: [0.031, 0, 0], radius: 0.015}
    - {link: right_wrist_yaw_link, a: [0.01496, -0.001082, 0], b: [0.02654, -0.001918, 0], radius: 0.015}
    - {link: right_rubber_hand, a: [0.02494, 0.001377, 0.001002], b: [0.08228, 0.004541, 0.003306], radius: 0.025}
    - {link: head_link, a: [0.006615, 0.0003697, 0.4941], b: [0.003919, 0.0002283, 0.4056], radius: 0.0525}
  ignore_pairs:   # pairs touching at q = 0 that are neighbours across links without capsules, or that no actuated joint moves apart
    - [waist_yaw_link, torso_link]
