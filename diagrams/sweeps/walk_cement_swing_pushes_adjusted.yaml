# The walking push envelope of walk_cement_swing_pushes.yaml with the step
# adjustment on (controller.behavior.step_adjustment, docs/walking.md), for
# the side-by-side table of docs/robustness.md.  Everything else the same.
#
# Pushes while walking (walk_cement.yaml, the hardware gait: 3.5 s steps,
# 1.3125 s double support, so 2.1875 s of swing): during the swing of step
# 2 (the third step, the left foot swinging, the right foot the stance) at
# 20 %, 45 % and 70 % of its planned single support (push.swing_step and
# push.swing_fraction: the push starts at t = 9.75, 10.30 and 10.84 s of
# the plan's nominal schedule; docs/robustness.md), in eight horizontal
# directions 45 deg apart: per phase and direction, a bisection of the
# force of a 0.1 s push on the back at chest height between 0 and 400 N
# (0-40 N s) to within 10 N (1 N s).
#
# Each run ends at t = 18 s, two steps (7 s) after step 2's swing ends at
# 11.5 s, rather than after the whole 35 s plan, so walk_completed (every
# planned step) cannot hold; the criterion is walking: not fallen, the
# behaviour not in its safe mode (a failed step), and every step planned
# to land more than 0.5 s before the end landed (here steps 0-3; step 4
# is in its swing).  A push that makes THOR stop and stand counts as a
# failure.
# At most 8 runs per case, 24 cases (the zero push is one run for each
# phase):
#   thor-drake sweep diagrams/sweeps/walk_cement_swing_pushes_adjusted.yaml \
#       --out swing_pushes_adjusted
scenario: ../walk_cement.yaml
duration_s: 18.0
success: walking
fixed:
  controller.behavior.step_adjustment: true
  # A fallen run ends 1 s after the fall is seen: its outcome is known.
  metrics.stop_after_fall_s: 1.0
  push.swing_step: 2
  push.duration_s: 0.1
axes:
  push.swing_fraction: [0.2, 0.45, 0.7]
bisect:
  key: push.force_n
  directions: [[1, 0, 0], [1, 1, 0], [0, 1, 0], [-1, 1, 0],
               [-1, 0, 0], [-1, -1, 0], [0, -1, 0], [1, -1, 0]]
  low: 0.0
  high: 400.0
  tolerance: 10.0
