# THOR balancing in double support with the whole-body QP controller
# (Sec. 3.4), the Sec. 3.6.2 state estimator and the stand behaviour
# (Sec. 3.5.1): the DCM reference sits above the centre of the support
# polygon.  Ideal joint torques (actuation: ideal).  Optional push, e.g.
#   --set push.time_s=5 (add a push: block below).
simulation_duration: 10.0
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
    mode: double
    com_height_m: 0.80
metrics:
  settle_time_s: 3.0
