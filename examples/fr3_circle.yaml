# Franka FR3 (model of the installed franky_sim package; ee = the hand's TCP): a small
# horizontal circle at the robot's home pose with a per-axis speed limit, under MPIC.
# Simulation: `mpic simulate examples/fr3_circle.yaml`.
# Real robot:  `mpic run --robot franka --config examples/fr3_circle.yaml`.
name: fr3_circle
duration: 6.5
robot:
  model: fr3
impedance:
  mass: [3, 3, 3, 0.5, 0.5, 0.5]
  damping: [60, 60, 60, 20, 20, 20]
  stiffness: [300, 300, 300, 200, 200, 200]
controller:
  type: mpic
  horizon: 5
  rate: 1000                     # Hz (the FR3's torque interface runs at 1 kHz)
limits:
  velocity_min: -0.05            # m/s, x y z: the circle's 63 mm/s peak is cut to 50 mm/s
  velocity_max: 0.05
  jerk_min: -50                  # m/s^3
  jerk_max: 50
reference:
  type: circle
  start: 0.3
  radius: 0.04                   # m, well inside the FR3 workspace around its home pose
  period: 4.0                    # s per turn
  plane: xy
  ramp: 1.0
  turns: 1
scene:
  table: false                   # free space (the real setup has no table under the tool)
