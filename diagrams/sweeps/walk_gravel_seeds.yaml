# The gravel walk (walk_gravel.yaml, the whole 35 s plan) over 20 stone
# layouts: random_seed places and tilts the 1600 bed stones and the loose
# stone by each foothold (and draws the sensor noise).  Success:
# walk_completed (not fallen, every planned step touched down); the
# summary gives the success rate with its Wilson 95 % interval (20 of 20:
# [0.84, 1.00]).  One run took about 9 minutes of one core here.
#   thor-drake sweep diagrams/sweeps/walk_gravel_seeds.yaml --out gravel
scenario: ../walk_gravel.yaml
success: walk_completed
fixed:
  # A fallen run ends 1 s after the fall is seen: its outcome is known.
  metrics.stop_after_fall_s: 1.0
random:
  seed: 3
  count: 20
  axes:
    random_seed: {integers: [0, 4294967295]}
