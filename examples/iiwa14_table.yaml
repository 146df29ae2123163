# The iiwa 14 table task (paper Fig. 1 style): press 2 cm into the table, trace part of a
# rectangle that crosses the obstacle bar twice (the default `mpic simulate` task, the same
# impedance), with the paper's delta_u box, a 0.15 m/s speed bound and a 20 N bound on the
# spring force.
name: iiwa14_table
duration: 9.5
robot:
  model: iiwa14
impedance:                       # eq. 5, x y z rx ry rz: the paper's, except along the table normal
  mass: [5, 5, 10, 2, 2, 2]      # M_z 10 kg, not 5: the arm's own apparent mass along z is 8-11 kg
  damping: [77.5, 77.5, 63.2, 63.2, 63.2, 63.2]   # here, and below half of it the force fed
  stiffness: [300, 300, 100, 500, 500, 500]       # back on the table chatters (the tool hops);
                                 # K_z 100 N/m: 2 N at the 2 cm set-point (with 1 N the sliding
                                 # tool loses the contact for single samples). D: damping ratio 1.
                                 # docs/performance.md, "Contact fidelity of the default task"
controller:
  type: mpic
  horizon: 5
  rate: 500
  force_feedthrough: true        # the delta_u box passes the answer to a force change (eq. 6):
                                 # without it the tool hits the table with 259 N, not 63 N
limits:
  delta_u_min: [-0.1, -0.1, -0.1, -0.1, -0.1, -0.1]     # m/s^2 per step (paper)
  delta_u_max: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
  velocity_min: [-0.15, -0.15, null]                     # m/s (soft)
  velocity_max: [0.15, 0.15, null]
  force_max: [20, 20, 20]                                # N: steady spring force bound
reference:
  type: waypoints
  start: 0.3
  points:                                                # relative to the start pose (5 cm above the table)
    - [0, 0, -0.07]
    - [0.1, 0, -0.07]
    - [0.1, 0.2, -0.07]
    - [-0.05, 0.2, -0.07]
    - [-0.05, 0, -0.07]
    - [0, 0, -0.07]
  durations: [1.5, 1.0, 2.0, 1.5, 2.0, 1.0]
scene:
  table: true
  obstacle:
    center: [0.0, 0.12]          # task frame x y [m]
    half_size: [0.10, 0.015, 0.03]
