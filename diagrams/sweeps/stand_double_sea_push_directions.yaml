# stand_double_push_directions.yaml through the SEA chain
# (stand_double_sea.yaml: the QP's torques over the 500 Hz bus to the
# joint impedance and force loops and the series elastic actuators, the
# plant at 2 kHz): the largest push THOR survives in double support, in
# eight horizontal directions 45 deg apart, by bisection of the force of a
# 0.1 s push on the back at chest height at t = 4 s (after the 3 s
# settle), between 0 and 400 N (0-40 N s) to within 10 N (1 N s).
# Success: not fallen by the end of the 7 s run (2.9 s after the push).
# Compare the limits with the ideal-actuation sweep's.  At most 8 runs per
# direction (the zero push is one run for all eight):
#   thor-drake sweep diagrams/sweeps/stand_double_sea_push_directions.yaml \
#       --out push_directions_sea
scenario: ../stand_double_sea.yaml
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
