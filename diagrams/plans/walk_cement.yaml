# The hardware gait of Secs. 2.5.3 and 3.7.2 on flat ground: 0.175 m
# between consecutive footholds, 3.5 s steps with 1.3125 s of double
# support, 0.09 m swing apex, CoM height constant at the stand's 0.80 m.
# Eight forward steps, then the left foot closes beside the right, at a
# 5 cm apex: the closing swing ends beside the stance foot, so the hip
# barely flexes and a 9 cm lift comes from the knee, which at 9 cm took
# the ankle pitch to 54 deg of dorsiflexion, 1 deg from its hard stop
# (through the SEAs the swing ankle then shook by +-6 deg).
initial:
  left_foot: [0.0, 0.095, 0.0, 0.0]
  right_foot: [0.0, -0.095, 0.0, 0.0]
com_height_m: 0.80
single_support_com_height_m: 0.80
dt_s: 0.005
final_double_support_s: 1.3125
steps:
  - {foot: left, pose: [0.175, 0.095, 0.0, 0.0], duration_s: 3.5, double_support_s: 1.3125, swing_apex_m: 0.09}
  - {foot: right, pose: [0.350, -0.095, 0.0, 0.0], duration_s: 3.5, double_support_s: 1.3125, swing_apex_m: 0.09}
  - {foot: left, pose: [0.525, 0.095, 0.0, 0.0], duration_s: 3.5, double_support_s: 1.3125, swing_apex_m: 0.09}
  - {foot: right, pose: [0.700, -0.095, 0.0, 0.0], duration_s: 3.5, double_support_s: 1.3125, swing_apex_m: 0.09}
  - {foot: left, pose: [0.875, 0.095, 0.0, 0.0], duration_s: 3.5, double_support_s: 1.3125, swing_apex_m: 0.09}
  - {foot: right, pose: [1.050, -0.095, 0.0, 0.0], duration_s: 3.5, double_support_s: 1.3125, swing_apex_m: 0.09}
  - {foot: left, pose: [1.225, 0.095, 0.0, 0.0], duration_s: 3.5, double_support_s: 1.3125, swing_apex_m: 0.09}
  - {foot: right, pose: [1.400, -0.095, 0.0, 0.0], duration_s: 3.5, double_support_s: 1.3125, swing_apex_m: 0.09}
  - {foot: left, pose: [1.400, 0.095, 0.0, 0.0], duration_s: 3.5, double_support_s: 1.3125, swing_apex_m: 0.05}
