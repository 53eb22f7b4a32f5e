# The 4-step plan of Fig. 4.5 (dissertation Sec. 4.6): forward steps of
# increasing height (0.07, 0.14, 0.21, 0.28 m) on a left-turning arc
# (radius 2 m, 0.25 m per step, yaw +0.125 rad per step), 1 s steps with
# 0.33 s double support (0.67 s single support), CoM 0.85 m above the
# support foot in single support.  Feet 0.2 m apart.
initial:
  left_foot: [0.0, 0.1, 0.0, 0.0]
  right_foot: [0.0, -0.1, 0.0, 0.0]
com_height_m: 0.85
single_support_com_height_m: 0.85
dt_s: 0.005
final_double_support_s: 1.0
steps:
  - {foot: left, pose: [0.2369, 0.1148, 0.07, 0.125], duration_s: 1.0, double_support_s: 0.33, swing_apex_m: 0.09}
  - {foot: right, pose: [0.5195, -0.0347, 0.14, 0.25], duration_s: 1.0, double_support_s: 0.33, swing_apex_m: 0.09}
  - {foot: left, pose: [0.6959, 0.232, 0.21, 0.375], duration_s: 1.0, double_support_s: 0.33, swing_apex_m: 0.09}
  - {foot: right, pose: [1.0068, 0.1571, 0.28, 0.5], duration_s: 1.0, double_support_s: 0.33, swing_apex_m: 0.09}
