# Transmission friction of the leg SEAs during the cement walk through the
# SEA chain (walk_cement_sea.yaml, the whole 35 s plan; friction acts only
# in the SEA chain).  The breakaway force (stiction) at 0, 100, 200 and
# 300 N: 200 N is the dissertation's ("about 200 N of stiction",
# Sec. 3.6.1) and the default, 300 N is half as much again.  The kinetic
# (Coulomb) force goes with it at the default's ratio, 150 / 200, so the
# two are linked rather than crossed (a kinetic force above the breakaway
# one is an error).  10 seeded samples per cell (random_seed: the sensor
# and load-cell noise), the same in every cell.  Success: walk_completed.
# 40 runs of 35 s at the 2 kHz plant step.
#   thor-drake sweep diagrams/sweeps/walk_cement_sea_stiction.yaml \
#       --out stiction
scenario: ../walk_cement_sea.yaml
success: walk_completed
fixed:
  # A fallen run ends 1 s after the fall is seen: its outcome is known.
  metrics.stop_after_fall_s: 1.0
linked:
  actuation.sea.static_friction: [0.0, 100.0, 200.0, 300.0]
  actuation.sea.coulomb_friction: [0.0, 75.0, 150.0, 225.0]
random:
  seed: 4
  count: 10
  axes:
    random_seed: {integers: [0, 4294967295]}
