# Poise robot config for the ROBOTIS OP3 (URDF and its source: NOTICE.md beside this file).
# Frames (poise robot frames): body_link x forward, y left, z up; the foot links keep those axes;
# at q = 0 the arms stand out sideways (T-pose), the forearms along +-y.
# No waist: the action is the two 3-DoF arms. The URDF gives every joint the same placeholder
# range (+-2.8274 rad); joint_limits below are the arms' usable ranges (approximate). The URDF's
# collision geometry is meshes only: the capsules below are fitted to the links' joint offsets.
# The sole (0.12 x 0.066 m, 0.0305 m below the ankle-roll axis) is from the robot's published
# dimensions, not from the URDF.
name: robotis_op3
urdf: robotis_op3.urdf
base_foot: right
actuated_joints: [r_sho_pitch, r_sho_roll, r_el, l_sho_pitch, l_sho_roll, l_el]
stance: {}
nominal: {r_sho_roll: -1.1, l_sho_roll: 1.1, r_el: -0.3, l_el: 0.3}
joint_limits:
  r_sho_pitch: [-2.6, 2.6]
  l_sho_pitch: [-2.6, 2.6]
  r_sho_roll: [-1.55, 0.4]
  l_sho_roll: [-0.4, 1.55]
  r_el: [-1.6, 1.6]
  l_el: [-1.6, 1.6]
end_effectors:
  right: {link: r_el_link, tip: [-0.019, -0.13, 0]}
  left:  {link: l_el_link, tip: [-0.019, 0.13, 0]}
feet:
  right: {link: r_ank_roll_link, sole_center: [0.024, -0.019, -0.0305], forward: [1, 0, 0], up: [0, 0, 1], length: 0.12, width: 0.066}
  left:  {link: l_ank_roll_link, sole_center: [0.024, 0.019, -0.0305], forward: [1, 0, 0], up: [0, 0, 1], length: 0.12, width: 0.066}
collision:
  capsules:
    - {link: body_link, a: [-0.015, 0, 0.02], b: [-0.015, 0, 0.10], radius: 0.055}
    - {link: head_tilt_link, a: [0.005, 0.019, 0.02], b: [0.005, 0.019, 0.05], radius: 0.045}
    - {link: r_sho_roll_link, a: [-0.019, -0.02, 0], b: [-0.019, -0.08, 0], radius: 0.022}
    - {link: l_sho_roll_link, a: [-0.019, 0.02, 0], b: [-0.019, 0.08, 0], radius: 0.022}
    - {link: r_el_link, a: [-0.019, -0.02, 0], b: [-0.019, -0.12, 0], radius: 0.02}
    - {link: l_el_link, a: [-0.019, 0.02, 0], b: [-0.019, 0.12, 0], radius: 0.02}
    - {link: r_hip_pitch_link, a: [0, 0, -0.02], b: [0, 0, -0.09], radius: 0.025}
    - {link: l_hip_pitch_link, a: [0, 0, -0.02], b: [0, 0, -0.09], radius: 0.025}
    - {link: r_knee_link, a: [0, 0, -0.02], b: [0, 0, -0.09], radius: 0.022}
    - {link: l_knee_link, a: [0, 0, -0.02], b: [0, 0, -0.09], radius: 0.022}
    - {link: r_ank_roll_link, a: [-0.02, -0.019, -0.018], b: [0.07, -0.019, -0.018], radius: 0.013}
    - {link: l_ank_roll_link, a: [-0.02, 0.019, -0.018], b: [0.07, 0.019, -0.018], radius: 0.013}
  ignore_pairs:                     # neighbours across links without capsules (poise robot check)
    - [body_link, head_tilt_link]
    - [body_link, r_hip_pitch_link]
    - [body_link, l_hip_pitch_link]
