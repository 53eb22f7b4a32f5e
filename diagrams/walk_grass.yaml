# THOR walking the hardware gait of walk_cement.yaml on grass (Sec. 3.7.2,
# Fig. 3.8): the same plan and a controller block identical to
# walk_cement.yaml's (the controller knows nothing of the terrain).  The
# grass is a compliant, lossy layer that sinks 1.4 cm under THOR in double
# support (docs/terrain.md).
simulation_duration: 35.0
terrain: !Grass {}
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
