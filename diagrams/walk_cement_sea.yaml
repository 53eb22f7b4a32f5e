# walk_cement.yaml through the SEA chain: the whole-body QP's torque
# setpoints go over the 500 Hz bus to the joint impedance controllers, the
# force loop (PID + feedforward + notch + DOB) and the series elastic
# actuators of the legs; the upper body runs on stiff PD servos.  The plant
# steps at the 2 kHz force-loop rate (docs/sea.md).  Same plan and gains as
# walk_cement.yaml, plus what the hardware ran between the QP and the bus
# (Sec. 3.6.1): the eq. 3.23-3.24 setpoint conditioning (velocity setpoints
# by leaky integration, alpha = 75) with more inner-loop damping on the
# legs.  Without it the swing ankle does not hold the sole's orientation
# (docs/walking.md).  It walks to the same acceptance figures as the
# ideal walk (tests/test_walk_sea.py).
simulation_duration: 35.0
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
  low_level:
    leg_damping: 10.0
    ankle_damping: 4.0
  setpoints: {}
  behavior: !Walk
    plan: plans/walk_cement.yaml
    start_time_s: 1.0
    # The replan's eCMP from the new stance's centre, as before: through
    # the SEAs, the stance-toe start together with the kept schedule gave
    # a 21.6 mm RMS DCM error (either one alone: 4.9 / 5.1 mm;
    # docs/walking.md).
    replan_from_stance_ecmp: false
metrics:
  settle_time_s: 1.0
