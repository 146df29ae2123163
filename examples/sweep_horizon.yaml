# The paper's position case (mpic reproduce --case position, Fig. 3) as a task file, for
# `mpic sweep` over the horizon H and the delta_u box with sensor-noise seeds:
#
#   mpic sweep examples/sweep_horizon.yaml --grid controller.horizon=5,10,20 \
#     --grid "limits.delta_u_min+limits.delta_u_max=[-0.05,0.05],[-0.1,0.1],[-0.2,0.2]" \
#     --seeds 20 --out results/sweep_horizon
#
# 3 x 3 x 20 = 180 runs -> results/sweep_horizon/results.parquet, results.csv, report.md.
# The iiwa 14 on the table under MPIC at 500 Hz with the paper's impedance (the defaults of
# `impedance`), H = 5, |du| <= 0.1 and p_x >= -0.006 m; the reference goes 2 cm into the table
# and round the closed path of mpic.experiments.reproduce.PATH (offsets from the start pose p0, 5 cm above
# the table top; the first descent segment stops 1 mm above the table), a rigid bar across the
# +y segment.  Differences from `mpic reproduce`: the bar has the scene friction (0.1; reproduce
# makes it frictionless, which a task file cannot express), and the waypoints are relative to
# the measured p0 (reproduce: task-frame values).
name: sweep_horizon
duration: 19.3                    # 0.3 rest + 2.5 descent + 15.5 path + 1.0 settle [s]
seed: 0                           # sensor noise (--seeds overrides it)
robot:
  model: iiwa14
controller:
  type: mpic
  horizon: 5
  rate: 500
limits:
  delta_u_min: [-0.1, -0.1, -0.1, -0.1, -0.1, -0.1]   # m/s^2 per step (paper IV-B)
  delta_u_max: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
  position_min: [-0.006, null, null]                  # p_x >= -6 mm (task frame)
  position_frame: task
reference:
  type: waypoints
  start: 0.3
  points:
    - [0.0, 0.0, -0.049]          # 1 mm above the table top (60 % of the descent)
    - [0.0, 0.0, -0.07]           # 2 cm into the table
    - [0.10, 0.0, -0.07]
    - [0.10, 0.15, -0.07]         # into the bar
    - [0.01, 0.15, -0.07]         # along the bar
    - [-0.015, 0.04, -0.07]       # the x-extremum, 9 mm beyond the bound
    - [0.0, 0.0, -0.07]
  durations: [1.5, 1.0, 3.0, 3.5, 3.5, 3.0, 2.5]
scene:
  table: true
  obstacle:
    center: [0.06, 0.15]          # task frame x y [m] (mpic.experiments.reproduce.OBSTACLE)
    half_size: [0.10, 0.01, 0.03]
    yaw: -0.6108652              # -35 deg
