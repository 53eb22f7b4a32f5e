# THOR walking with toe-off (Sec. 4.6, Fig. 4.9): the step behaviour walks
# plans/toe_off.yaml (0.35 m between consecutive footholds, 1.5 s steps
# with 0.5 s double support), and the trailing foot toes off when its knee
# or ankle pitch reaches a soft limit (Sec. 3.5.2, docs/walking.md).  The
# controller block is walk_cement.yaml's but for the plan.  Ideal joint
# torques at the 500 Hz bus.
simulation_duration: 10.5
terrain: !Cement {}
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
    plan: plans/toe_off.yaml
    start_time_s: 1.0
metrics:
  settle_time_s: 1.0
