# The stand plant check through the full SEA chain: setpoints over the
# 500 Hz bus, joint impedance (eq. 2.20) on the motor controllers, the
# PID + feedforward + notch + DOB force loop and the series elastic
# actuators (friction, load-cell noise, quantization on) for the legs;
# stiff PD servos for the upper body.  The plant steps at the 2 kHz
# force-loop rate (see docs/sea.md for why it must).
simulation_duration: 3.0
plant:
  time_step: 0.0005
terrain: !Cement {}
initial:
  crouch_rad: 0.54
  drop_height_m: 0.02
actuation: !SeaActuation
  impedance: {damping: joint, gamma: 1.0}
controller: !PostureHold
  gains:
    hip_yaw_stiffness: 400.0
    hip_yaw_damping: 10.0
    leg_stiffness: 1500.0
    leg_damping: 20.0
    ankle_stiffness: 800.0
    ankle_damping: 5.0
