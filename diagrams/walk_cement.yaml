# THOR walking on cement with the hardware gait (Secs. 2.5.3, 3.7.2): the
# step behaviour (Sec. 3.5.2, Fig. 3.4) walks plans/walk_cement.yaml (eight
# 0.175 m steps of 3.5 s, 1.3125 s double support, 0.09 m apex, CoM at
# 0.80 m), the time-varying DCM plan (Ch. 4) replanned at each touchdown,
# the whole-body QP (Sec. 3.4) with the Table 3.1 weights and gains and the
# Sec. 3.7 integral gains.  Ideal joint torques at the 500 Hz bus.
# Walk another plan with --set controller.behavior.plan=OTHER.yaml.
simulation_duration: 35.0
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
    plan: plans/walk_cement.yaml
    start_time_s: 1.0
metrics:
  settle_time_s: 1.0
