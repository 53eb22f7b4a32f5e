# Benchmark plan of Sec. 4.6: a 6.0 s horizon (5 flat steps of 1.0 s with
# 0.33 s double support, then 1.0 s final double support), 5 ms samples,
# used with the 0.5 s MPC window by `thor-drake bench dcm`.
initial:
  left_foot: [0.0, 0.1, 0.0, 0.0]
  right_foot: [0.0, -0.1, 0.0, 0.0]
com_height_m: 0.80
single_support_com_height_m: 0.85
dt_s: 0.005
final_double_support_s: 1.0
steps:
  - {foot: left, pose: [0.2, 0.1, 0.0, 0.0], duration_s: 1.0, double_support_s: 0.33, swing_apex_m: 0.09}
  - {foot: right, pose: [0.4, -0.1, 0.0, 0.0], duration_s: 1.0, double_support_s: 0.33, swing_apex_m: 0.09}
  - {foot: left, pose: [0.6, 0.1, 0.0, 0.0], duration_s: 1.0, double_support_s: 0.33, swing_apex_m: 0.09}
  - {foot: right, pose: [0.8, -0.1, 0.0, 0.0], duration_s: 1.0, double_support_s: 0.33, swing_apex_m: 0.09}
  - {foot: left, pose: [0.8, 0.1, 0.0, 0.0], duration_s: 1.0, double_support_s: 0.33, swing_apex_m: 0.09}
