# stand_double through the SEA chain: the whole-body QP's torque setpoints
# go over the 500 Hz bus to the joint impedance controllers (eq. 2.20 with
# the QP's damping), the force loop (PID + feedforward + notch + DOB) and
# the series elastic actuators (friction, noise, quantization on); the
# upper body runs on stiff PD servos.  The plant steps at the 2 kHz
# force-loop rate (docs/sea.md).
simulation_duration: 10.0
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
    mode: double
    com_height_m: 0.80
metrics:
  settle_time_s: 3.0
