# THOR walking the hardware gait of walk_cement.yaml on cement with debris
# the plan does not know (Sec. 3.7.3, Fig. 3.13 right): three small boards
# fixed on the path, placed by random_seed.  Same plan and controller block
# as walk_cement.yaml.
simulation_duration: 35.0
terrain: !Cement
  features:
    - !Debris {center_xy: [0.6, 0.0], size_xy: [0.6, 0.35], count: 3}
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
