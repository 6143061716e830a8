# Poise robot config for the ROBOTIS OP3 (URDF and its source: NOTICE.md beside this file).
# Made by `poise robot init --urdf robotis_op3.urdf --out robotis_op3.yaml` (its draft, unedited:
# docs/results/robot_init/robotis_op3.draft.yaml), then two edits, each marked "edited", after
# `poise robot frames` and `poise robot check`:
# - joint_limits: the URDF gives every joint the same placeholder range (+-2.8274 rad; check's
#   limits.placeholder); the arms' usable ranges below are approximate, not the maker's;
# - the soles: the URDF has no collision primitives, so init sized them from the foot links'
#   inertia (0.116 x 0.083 m, 0.037 m below the ankle-roll axis); the robot's published sole is
#   0.12 x 0.066 m, 0.0305 m below it.
# Frames: body_link x forward, y left, z up; at q = 0 the arms stand out sideways (T-pose), the
# forearms along +-y. No waist: the action is the two 3-DoF arms.
name: robotis_op3
urdf: robotis_op3.urdf
base_foot: right
# The waist (joints both arms hang from) and the two arms, from the torso out.
actuated_joints: [r_sho_pitch, r_sho_roll, r_el, l_sho_pitch, l_sho_roll, l_el]
stance: {}   # legs and the rest at 0 (moved into their limits where 0 is outside)
nominal: {}   # the URDF's zero pose; change it if the arms are out sideways
joint_limits:   # edited: the URDF's ranges are placeholders (approximate usable ranges)
  r_sho_pitch: [-2.6, 2.6]
  l_sho_pitch: [-2.6, 2.6]
  r_sho_roll: [-1.55, 0.4]
  l_sho_roll: [-0.4, 1.55]
  r_el: [-1.6, 1.6]
  l_el: [-1.6, 1.6]
end_effectors:   # the arm chains' last links; tip at twice the link's centre of mass when it is off the origin, else the origin: measure it with frames
  right: {link: r_el_link, tip: [-0.038, -0.1407, 0.0076]}
  left:  {link: l_el_link, tip: [-0.038, 0.1407, 0.0076]}
feet:
  right: {link: r_ank_roll_link, sole_center: [0.024, -0.019, -0.0305], forward: [1, 0, 0], up: [0, 0, 1], length: 0.12, width: 0.066}   # edited: the published sole
  left: {link: l_ank_roll_link, sole_center: [0.024, 0.019, -0.0305], forward: [1, 0, 0], up: [0, 0, 1], length: 0.12, width: 0.066}   # edited: the published sole
collision:
  capsules:   # from each link's origin to its child joint; radius from a collision primitive, else a quarter of the length;
              # heavy links off the limbs (a head) from their inertia's solid box
    - {link: body_link, a: [-0.0005, 0, 0.048], b: [-0.0005, 0, 0.063], radius: 0.048}
    - {link: l_hip_roll_link, a: [0.01178, 0.009287, 0], b: [0.01232, 0.009713, 0], radius: 0.015}
    - {link: l_hip_pitch_link, a: [0, 0, -0.02754], b: [0, 0, -0.08261], radius: 0.02754}
    - {link: l_knee_link, a: [0, 0, -0.0275], b: [0, 0, -0.0825], radius: 0.0275}
    - {link: l_ank_pitch_link, a: [-0.01178, -0.009287, 0], b: [-0.01232, -0.009713, 0], radius: 0.015}
    - {link: l_ank_roll_link, a: [0.01187, 0.005185, -0.0138], b: [0.0356, 0.01556, -0.0414], radius: 0.01892}
    - {link: l_sho_roll_link, a: [0, 0.0226, 0], b: [0, 0.0678, -7.5e-05], radius: 0.0226}
    - {link: l_el_link, a: [-0.006511, 0.0241, 0.001302], b: [-0.03149, 0.1166, 0.006298], radius: 0.025}
    - {link: r_hip_roll_link, a: [0.01178, -0.009287, 0], b: [0.01232, -0.009713, 0], radius: 0.015}
    - {link: r_hip_pitch_link, a: [0, 0, -0.02754], b: [0, 0, -0.08261], radius: 0.02754}
    - {link: r_knee_link, a: [0, 0, -0.0275], b: [0, 0, -0.0825], radius: 0.0275}
    - {link: r_ank_pitch_link, a: [-0.01178, 0.009287, 0], b: [-0.01232, 0.009713, 0], radius: 0.015}
    - {link: r_ank_roll_link, a: [0.01187, -0.005185, -0.0138], b: [0.0356, -0.01556, -0.0414], radius: 0.01892}
    - {link: r_sho_roll_link, a: [0, -0.0226, 0], b: [0, -0.0678, -7.5e-05], radius: 0.0226}
    - {link: r_el_link, a: [-0.006511, -0.0241, 0.001302], b: [-0.03149, -0.1166, 0.006298], radius: 0.025}
    - {link: head_tilt_link, a: [0.00435, -0.01891, 0.0417], b: [0.0002501, -0.01835, 0.0137], radius: 0.02657}
  ignore_pairs:   # pairs touching at q = 0 that are neighbours across links without capsules, or that no actuated joint moves apart
    - [l_knee_link, l_ank_roll_link]
    - [r_knee_link, r_ank_roll_link]
