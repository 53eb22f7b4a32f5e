# Frame loss on the 500 Hz setpoint bus during the cement walk through the
# SEA chain (walk_cement_sea.yaml, the whole 35 s plan; only the SEA
# chain models the bus, actuation.bus): each frame lost with probability
# 0, 5 %, 10 % or 20 %, a lost frame leaving the motor controllers on the
# previous setpoints.  10 seeded samples per cell (random_seed: which
# frames are lost, and the sensor and load-cell noise), the same in every
# cell.  Success: walk_completed.  40 runs of 35 s at the 2 kHz plant
# step: the most expensive of the shipped sweeps.
#   thor-drake sweep diagrams/sweeps/walk_cement_sea_bus_loss.yaml \
#       --out bus_loss
scenario: ../walk_cement_sea.yaml
success: walk_completed
fixed:
  # A fallen run ends 1 s after the fall is seen: its outcome is known.
  metrics.stop_after_fall_s: 1.0
axes:
  actuation.bus.drop_probability: [0.0, 0.05, 0.1, 0.2]
random:
  seed: 2
  count: 10
  axes:
    random_seed: {integers: [0, 4294967295]}
