# The largest push THOR survives balancing on its right foot
# (stand_single.yaml), in eight horizontal directions 45 deg apart: per
# direction, a bisection of the push force (0.1 s on the back at chest
# height, at t = 5 s: the left foot is up from t = 3 s, the metrics settle
# from 3.5 s) between 0 and 400 N (0-40 N s) to within 10 N (1 N s).
# Success: not fallen by the end of the 8 s run (2.9 s after the push).
# The scenario's own push block (200 N forward) is replaced by the
# bisected force.  At most 8 runs per direction (the zero push is one run
# for all eight):
#   thor-drake sweep diagrams/sweeps/stand_single_push_directions.yaml \
#       --out push_directions_single
scenario: ../stand_single.yaml
duration_s: 8.0
success: not_fell
fixed:
  # A fallen run ends 1 s after the fall is seen: its outcome is known.
  metrics.stop_after_fall_s: 1.0
  push.time_s: 5.0
  push.duration_s: 0.1
bisect:
  key: push.force_n
  directions: [[1, 0, 0], [1, 1, 0], [0, 1, 0], [-1, 1, 0],
               [-1, 0, 0], [-1, -1, 0], [0, -1, 0], [1, -1, 0]]
  low: 0.0
  high: 400.0
  tolerance: 10.0
