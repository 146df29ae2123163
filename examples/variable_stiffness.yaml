# Online variable impedance on the iiwa 14 table scene: stiff (1200 N/m) in free motion, soft
# (300 N/m in x y, 250 N/m along the table normal) while the tool touches the table, switched on
# the measured contact force, every change passed through a small energy tank.
#
# The tool goes down 2.5 cm into the table (the contact force rises past 3 N: the impedance
# softens, which releases spring energy into the tank), slides 10 cm along x (friction stretches
# the x spring), lifts off (the force falls below 0.3 N: back to stiff) and returns.  Raising the
# stiffness while the springs are still stretched would put energy into the system that the
# tank does not hold: the tank applies the change only in part, and the applied stiffness
# catches up with the desired one as the errors shrink (tank_limited = 1 in the log).
#
#   mpic simulate examples/variable_stiffness.yaml --out results/variable_stiffness
#   -> results/variable_stiffness/variable_stiffness.csv and variable_impedance.png
name: variable_stiffness
duration: 6.0
robot:
  model: iiwa14
impedance:                            # the base impedance: free motion (and t = 0)
  mass: [5, 5, 5, 2, 2, 2]
  damping: [155, 155, 155, 63.2, 63.2, 63.2]         # 2 sqrt(M K): critically damped
  stiffness: [1200, 1200, 1200, 500, 500, 500]
  schedule:
    type: contact
    force_threshold: 3.0              # N: |f_xyz| above it -> the contact impedance
    release_threshold: 0.3            # N: below it -> the base again (hysteresis)
    contact:                          # omitted mass: the base one
      stiffness: [300, 300, 250, 500, 500, 500]
      damping: [77.5, 77.5, 70.7, 63.2, 63.2, 63.2]
tank:                                 # J: a small tank, so that the stiffening after lift-off is limited
  energy: 0.01
  energy_min: 0.005
  energy_max: 0.015
controller:
  type: mpic
  horizon: 5
  rate: 500
limits:                               # no du box: a 1200 N/m spring hitting the table under the
  velocity_min: [-0.15, -0.15, null]  # paper's du box of iiwa14_table.yaml bounces
  velocity_max: [0.15, 0.15, null]
reference:
  type: waypoints
  start: 0.3
  points:                             # relative to the start pose (5 cm above the table)
    - [0, 0, -0.075]
    - [0.1, 0, -0.075]
    - [0.1, 0, 0]
    - [0, 0, 0]
  durations: [1.5, 1.5, 1.0, 1.0]
scene:
  table: true
