# The debris walk (walk_debris.yaml, the whole 35 s plan) over 20 debris
# layouts: random_seed places the three boards on the path (and draws the
# sensor noise).  Success: walk_completed (not fallen, every planned step
# touched down); the summary gives the success rate with its Wilson 95 %
# interval (20 of 20: [0.84, 1.00]).
#   thor-drake sweep diagrams/sweeps/walk_debris_seeds.yaml --out debris
scenario: ../walk_debris.yaml
success: walk_completed
fixed:
  # A fallen run ends 1 s after the fall is seen: its outcome is known.
  metrics.stop_after_fall_s: 1.0
random:
  seed: 4
  count: 20
  axes:
    random_seed: {integers: [0, 4294967295]}
