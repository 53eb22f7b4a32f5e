# The long-stride walk of Fig. 4.9 (dissertation Sec. 4.6): 0.35 m
# between consecutive footholds, 1.5 s steps with 0.5 s double support,
# 0.08 m swing apex, CoM height constant at the stand's 0.80 m.  The first
# step is half a stride (the feet start side by side); the last one
# closes the left foot beside the right.  From the third step on, the
# trailing foot starts each double support 0.35 m behind the leading one.
initial:
  left_foot: [0.0, 0.095, 0.0, 0.0]
  right_foot: [0.0, -0.095, 0.0, 0.0]
com_height_m: 0.80
single_support_com_height_m: 0.80
dt_s: 0.005
final_double_support_s: 1.0
steps:
  - {foot: left, pose: [0.175, 0.095, 0.0, 0.0], duration_s: 1.5, double_support_s: 0.5, swing_apex_m: 0.08}
  - {foot: right, pose: [0.525, -0.095, 0.0, 0.0], duration_s: 1.5, double_support_s: 0.5, swing_apex_m: 0.08}
  - {foot: left, pose: [0.875, 0.095, 0.0, 0.0], duration_s: 1.5, double_support_s: 0.5, swing_apex_m: 0.08}
  - {foot: right, pose: [1.225, -0.095, 0.0, 0.0], duration_s: 1.5, double_support_s: 0.5, swing_apex_m: 0.08}
  - {foot: left, pose: [1.225, 0.095, 0.0, 0.0], duration_s: 1.5, double_support_s: 0.5, swing_apex_m: 0.08}
