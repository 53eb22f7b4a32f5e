# walk_cement.yaml through the SEA chain: the whole-body QP's torque
# setpoints go over the 500 Hz bus to the joint impedance controllers, the
# force loop (PID + feedforward + notch + DOB) and the series elastic
# actuators of the legs; the upper body runs on stiff PD servos.  The plant
# steps at the 2 kHz force-loop rate (docs/sea.md).  Same plan, same
# controller block as walk_cement.yaml.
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
  behavior: !Walk
    plan: plans/walk_cement.yaml
    start_time_s: 1.0
metrics:
  settle_time_s: 1.0
