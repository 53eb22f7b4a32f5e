# Four flat forward steps (0.25 m stride); the last step brings the feet
# side by side.  0.8 s steps with 0.2 s double support.
initial:
  left_foot: [0.0, 0.1, 0.0, 0.0]
  right_foot: [0.0, -0.1, 0.0, 0.0]
com_height_m: 0.80
single_support_com_height_m: 0.85
dt_s: 0.005
final_double_support_s: 0.8
steps:
  - {foot: left, pose: [0.25, 0.1, 0.0, 0.0], duration_s: 0.8, double_support_s: 0.2, swing_apex_m: 0.09}
  - {foot: right, pose: [0.5, -0.1, 0.0, 0.0], duration_s: 0.8, double_support_s: 0.2, swing_apex_m: 0.09}
  - {foot: left, pose: [0.75, 0.1, 0.0, 0.0], duration_s: 0.8, double_support_s: 0.2, swing_apex_m: 0.09}
  - {foot: right, pose: [0.75, -0.1, 0.0, 0.0], duration_s: 0.8, double_support_s: 0.2, swing_apex_m: 0.09}
