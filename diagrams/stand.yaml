# THOR dropped 2 cm onto cement and held in the nominal crouch (CoM about
# 0.80 m) by stiff joint impedance through the station's setpoint ports.
# A plant check: there is no balance controller in this scenario.
simulation_duration: 5.0
terrain: !Cement {}
initial:
  crouch_rad: 0.54
  drop_height_m: 0.02
actuation: !IdealActuation
  bus_rate_hz: 500.0
controller: !PostureHold
  gains:
    leg_stiffness: 2000.0
    leg_damping: 40.0
