# The cinder-block walk of Fig. 4.7 (dissertation Sec. 4.6) laid out for
# diagrams/cinder_blocks.yaml: 1.6 s steps with 0.32 s double support,
# 0.2 m between consecutive footholds, the CoM 0.85 m above the support
# foot in single support.  The feet walk in two lanes 0.24 m apart (the
# first two steps widen the 0.19 m start stance), each foot on its own
# blocks: the left foot onto a 0.075 m block, the right foot from the
# ground onto a 0.15 m block, the left foot off its 0.075 m block onto a
# 0.15 m one, the right foot closes beside it.  Every sole lies on one
# level with at least 4 cm to each block edge (3 cm laterally); the 5 cm
# swing apex is above the higher of the two footholds of a step, which is
# the highest edge each swing passes.
initial:
  left_foot: [0.0, 0.095, 0.0, 0.0]
  right_foot: [0.0, -0.095, 0.0, 0.0]
com_height_m: 0.80
single_support_com_height_m: 0.85
dt_s: 0.005
final_double_support_s: 1.0
steps:
  - {foot: right, pose: [0.2, -0.12, 0.0, 0.0], duration_s: 1.6, double_support_s: 0.32, swing_apex_m: 0.05}
  - {foot: left, pose: [0.4, 0.12, 0.075, 0.0], duration_s: 1.6, double_support_s: 0.32, swing_apex_m: 0.05}
  - {foot: right, pose: [0.6, -0.12, 0.15, 0.0], duration_s: 1.6, double_support_s: 0.32, swing_apex_m: 0.05}
  - {foot: left, pose: [0.8, 0.12, 0.15, 0.0], duration_s: 1.6, double_support_s: 0.32, swing_apex_m: 0.05}
  - {foot: right, pose: [0.8, -0.12, 0.15, 0.0], duration_s: 1.6, double_support_s: 0.32, swing_apex_m: 0.05}
