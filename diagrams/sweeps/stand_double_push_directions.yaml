# The largest push THOR survives in double support (stand_double.yaml), in
# eight horizontal directions 45 deg apart: per direction, a bisection of
# the push force (0.1 s on the back at chest height, at t = 4 s, after the
# 3 s settle) between 0 and 400 N (0-40 N s) to within 10 N (1 N s).
# Success: not fallen by the end of the 7 s run (2.9 s after the push).
# At most 8 runs per direction (the zero push is one run for all eight):
#   thor-drake sweep diagrams/sweeps/stand_double_push_directions.yaml \
#       --out push_directions
# writes summary.md, the limit per direction and limits_polar.png, the
# largest impulse per direction (docs/robustness.md).
scenario: ../stand_double.yaml
duration_s: 7.0
success: not_fell
fixed:
  # A fallen run ends 1 s after the fall is seen: its outcome is known.
  metrics.stop_after_fall_s: 1.0
  push.time_s: 4.0
  push.duration_s: 0.1
bisect:
  key: push.force_n
  directions: [[1, 0, 0], [1, 1, 0], [0, 1, 0], [-1, 1, 0],
               [-1, 0, 0], [-1, -1, 0], [0, -1, 0], [1, -1, 0]]
  low: 0.0
  high: 400.0
  tolerance: 10.0
