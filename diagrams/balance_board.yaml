# THOR standing on a balance board (Fig. 3.13, left; Sec. 3.7.3): the
# board pitches on a free hinge (no spring), so under the robot it is an
# inverted pendulum, stopped at +-12 deg.  The controller block, plant,
# actuation and start pose are those of stand_double.yaml: the controller
# models flat ground and knows nothing of the board.  The start pose puts
# the sole centres 3.5 cm ahead of the hinge, so the board tips forward
# onto its stop within 0.2 s and THOR stands on the 12 deg incline (with
# the sole centres over the hinge the board rocks +-9 deg for 0.7 s and
# settles on a stop picked by that transient; no stance keeps it level,
# the CoP being pinned to the hinge line: docs/terrain.md).  At
# t = 2 s a push on the chest from the front, 45 N for 0.1 s (4.5 N s),
# lifts the board 5 deg off its stop and THOR brings it back, the soles
# flat on the board throughout.  Pushes of 6 N s and more swing the board
# over to its other stop; 25 N s falls (docs/terrain.md).
simulation_duration: 5.0
terrain: !BalanceBoard {}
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
    mode: double
    com_height_m: 0.80
# The front of the torso box (x = +0.11 in the torso frame) at chest
# height: a backward push lifts the board's front end off its stop.
push:
  body: torso
  time_s: 2.0
  duration_s: 0.1
  force_n: [-45.0, 0.0, 0.0]
  point_m: [0.11, 0.0, 0.30]
# The board is on its stop from 0.2 s; the steady window holds the push.
metrics:
  settle_time_s: 1.5
