# THOR walking the hardware gait of walk_cement.yaml on gravel (Sec. 3.7.2,
# Fig. 3.8): the same plan and a controller block identical to
# walk_cement.yaml's (the controller knows nothing of the terrain).  The
# path from x = 0.20 m on is a bed of 2-3 cm stones fixed in random tilts
# (up to 20 deg), sunk 11 mm so that a sole rests on the highest few,
# 6-7 mm above the cement around it, tilted by a degree or two and
# rocking as it loads and unloads; by each foothold one loose 8-14 mm
# stone, about flush with the bed, shifts underfoot (docs/terrain.md,
# "The gravel walk").  Stone layouts follow random_seed.
simulation_duration: 35.0
terrain: !Gravel
  center_xy: [0.965, 0.0]
  size_xy: [1.53, 0.8]
  num_pieces: 1600
  piece_size_max: 0.03
  embed_depth: 0.011
  features:
    - !LooseStones {per_foothold: 1, size_min: 0.008, size_max: 0.014,
                    rigid: true}
# Each sole is a compliant pressure patch (docs/terrain.md).
plant:
  contact_model: hydroelastic_with_fallback
initial:
  crouch_rad: 0.54
  drop_height_m: 0.005
actuation: !IdealActuation
  bus_rate_hz: 500.0
controller: !WholeBodyQp
  rate_hz: 150.0
  solver: quadprog
  # The minimum corner force and the CoP regularization (docs/wbc.md):
  # each sole stays near flat on compliant ground.
  rho_min_n: 4.0
  weights: {cop_regularization: 0.03}
  behavior: !Walk
    plan: plans/walk_cement.yaml
    start_time_s: 1.0
metrics:
  settle_time_s: 1.0
