# THOR walking over cinder blocks 0.075 and 0.15 m tall (dissertation
# Sec. 4.6, Figs. 4.7-4.8): plans/cinder_blocks.yaml, 1.6 s steps with
# 0.32 s double support, the CoM 0.85 m above the support foot in single
# support, the DCM plan recomputed at each touchdown over a 3-step
# preview, the Sec. 4.6 DCM gains (k_xi = 2.0, k_Xi = 0.3), the step
# controller at 200 Hz (Sec. 4.6).  Ideal joint torques at the 500 Hz bus.
simulation_duration: 10.0
terrain: !CinderBlocks
  blocks:
    # Left lane (y = +0.12): 0.075 m, then 0.15 m.
    - {center_xy: [0.435, 0.12], size_xy: [0.33, 0.2], height: 0.075}
    - {center_xy: [0.835, 0.12], size_xy: [0.33, 0.2], height: 0.15}
    # Right lane (y = -0.12): one 0.15 m surface for two footholds.
    - {center_xy: [0.735, -0.12], size_xy: [0.53, 0.2], height: 0.15}
# Each sole is a compliant pressure patch (docs/terrain.md).
plant:
  contact_model: hydroelastic_with_fallback
initial:
  crouch_rad: 0.54
  drop_height_m: 0.005
actuation: !IdealActuation
  bus_rate_hz: 500.0
controller: !WholeBodyQp
  rate_hz: 200.0
  solver: quadprog
  dcm_kp: [2.0, 2.0, 2.0]
  dcm_ki: [0.3, 0.3, 0.3]
  behavior: !Walk
    plan: plans/cinder_blocks.yaml
    start_time_s: 1.0
    preview_steps: 3
    # Sec. 4.6's walk has no toe-off (that is Fig. 4.9's): with the
    # reactive toe-off on, the left foot pivots as the right foot steps up
    # onto the 0.15 m block and the robot falls at 5.0 s (torso tilt).
    toe_off: false
    # Lift first, move at the apex height, then descend: the sole clears
    # the block edges by the plan's swing apex (docs/walking.md).
    swing_lift_fraction: 0.25
    swing_xy_fraction: 0.75
    # The faster descent lags the reference by about 1 cm: aim 2 cm below
    # the foothold so the foot lands by the planned time.
    touchdown_depth_m: 0.02
metrics:
  settle_time_s: 1.0
