# THOR balancing on the right foot (Fig. 3.6): starts in double support,
# shifts the CoM over the right foot (0.5-2.0 s), unloads the left foot
# (1.8-2.2 s) and lifts it 5 cm by t = 3 s, then balances on the right
# foot.  A forward push on the torso's back at t = 5 s: 200 N for 0.1 s
# (20 N s).  Remove the push block for the unperturbed behaviour.
simulation_duration: 8.0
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
