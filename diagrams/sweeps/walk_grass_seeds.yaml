# The grass walk (walk_grass.yaml, the whole 35 s plan) over 20 sensor
# noise seeds: the grass layer is the same in every run (it has no random
# element), random_seed draws the encoder, AHRS and F/T noise.  Success:
# walk_completed (not fallen, every planned step touched down); the
# summary gives the success rate with its Wilson 95 % interval (20 of 20:
# [0.84, 1.00]).
#   thor-drake sweep diagrams/sweeps/walk_grass_seeds.yaml --out grass
scenario: ../walk_grass.yaml
success: walk_completed
fixed:
  # A fallen run ends 1 s after the fall is seen: its outcome is known.
  metrics.stop_after_fall_s: 1.0
random:
  seed: 5
  count: 20
  axes:
    random_seed: {integers: [0, 4294967295]}
