# stand_single through the SEA chain (see stand_double_sea.yaml): THOR
# shifts over the right foot, lifts the left foot 5 cm by t = 3 s and
# balances on the right foot; a forward push on the torso's back at t = 5 s,
# 200 N for 0.1 s (20 N s).  The plant steps at the 2 kHz force-loop rate.
simulation_duration: 8.0
plant:
  time_step: 0.0005
terrain: !Cement {}
initial:
  crouch_rad: 0.54
  drop_height_m: 0.005
actuation: !SeaActuation {}
controller: !WholeBodyQp
  rate_hz: 150.0
  solver: quadprog
  behavior: !Stand
    mode: single
    support_foot: right
    com_height_m: 0.80
    shift_start_s: 0.5
    shift_end_s: 2.0
    unload_start_s: 1.8
    unload_end_s: 2.2
    lift_end_s: 3.0
    lift_height_m: 0.05
push:
  body: torso
  time_s: 5.0
  duration_s: 0.1
  force_n: [200.0, 0.0, 0.0]
metrics:
  settle_time_s: 3.5
