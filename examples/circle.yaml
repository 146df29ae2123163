# A 5 cm circle in the horizontal plane at 63 mm/s, started and stopped smoothly, under
# MPIC with a per-axis speed limit of 80 mm/s and a jerk bound.  The same file runs on any
# arm: `mpic simulate examples/circle.yaml --robot fr3` (or iiwa14, or a model file).
name: circle
duration: 6.5
robot:
  model: iiwa14
impedance:                       # eq. 5, x y z rx ry rz
  mass: [5, 5, 5, 2, 2, 2]
  damping: [77.5, 77.5, 31.6, 63.2, 63.2, 63.2]
  stiffness: [300, 300, 50, 500, 500, 500]
controller:
  type: mpic
  horizon: 5
  rate: 500                      # Hz
limits:
  velocity_min: -0.08            # m/s, x y z
  velocity_max: 0.08
  jerk_min: -50                  # m/s^3 (delta_u box = jerk * dt)
  jerk_max: 50
reference:
  type: circle
  start: 0.3                     # s
  radius: 0.05                   # m
  period: 5.0                    # s per turn: 63 mm/s at full speed
  plane: xy
  ramp: 1.0                      # s to full speed and back to rest
  turns: 1
scene:
  table: true
