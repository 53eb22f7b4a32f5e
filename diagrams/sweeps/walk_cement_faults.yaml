# Faults on the cement walk (walk_cement.yaml, the whole 35 s plan): the
# sensor noise and the controller's model of the robot.  A grid of
#   - sensors.noise_scale: every sensor noise RMS (AHRS attitude and rate,
#     foot F/T forces and torques) at 1, 2, 3 and 5 times its default;
#   - controller.model_error.mass_fraction: every link's mass in the
#     controller's model off by up to +-10 % (0: the exact model);
# with 10 seeded samples per cell, the same in every cell: random_seed
# (the sensor noise draws) and controller.model_error.seed (which link is
# off by how much).  Success: walk_completed (not fallen, every planned
# step touched down).  80 runs; the Wilson intervals of 10 runs per cell
# are wide (10 of 10: [0.72, 1.00]).  Frame loss on the setpoint bus
# needs the SEA chain's bus: walk_cement_sea_bus_loss.yaml.
#   thor-drake sweep diagrams/sweeps/walk_cement_faults.yaml --out faults
scenario: ../walk_cement.yaml
success: walk_completed
fixed:
  # A fallen run ends 1 s after the fall is seen: its outcome is known.
  metrics.stop_after_fall_s: 1.0
axes:
  sensors.noise_scale: [1.0, 2.0, 3.0, 5.0]
  controller.model_error.mass_fraction: [0.0, 0.1]
random:
  seed: 1
  count: 10
  axes:
    random_seed: {integers: [0, 4294967295]}
    controller.model_error.seed: {integers: [0, 4294967295]}
