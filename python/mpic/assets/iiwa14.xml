<!--
  KUKA LBR iiwa 14 R820, torque-controlled, for the mpic simulation.

  Written for this project as an MJCF model.  Sources of the numbers (facts only):
  * Kinematics: the LBR iiwa 14 R820 link offsets published by KUKA
    (0.1575, 0.2025, 0.2045, 0.2155, 0.1845, 0.2155, 0.081 m, media flange 0.045 m),
    with the per-link frame conventions of Drake's iiwa14 description
    (iiwa14_no_collision_core.urdf), so that its inertial data applies unchanged and
    the visual meshes of MuJoCo Menagerie's kuka_iiwa_14 line up with the bodies.
  * Masses, centres of mass and inertias of links 1..7: Drake's iiwa14 description
    (iiwa14_no_collision_core.urdf, "inertial" elements).
  * Joint ranges (deg): +-170 +-120 +-170 +-120 +-170 +-120 +-175;
    maximum joint torques (Nm): 320 320 176 176 110 40 40 (KUKA data sheet).
  * Joint damping 0.5 Nms/rad (same as Drake's description); rotor armature is a
    modelling choice (reflected rotor inertia, larger on the big joints), needed for a
    stable wrist with 1 ms steps.
  * Tool side: a 6-axis F/T sensor shaped like an ATI Mini40 (diameter 40 mm,
    height 12.2 mm, about 50 g) and a spherical probe (rod + ball, radius 10 mm).
    Site "ft_site" (sensor frame, on the tool-side face) carries the force/torque
    sensors; site "tip" (end-effector frame) is the outer pole of the probe ball,
    z axis pointing out of the tool.

  Units: SI (m, kg, kg m^2, rad, N, Nm).  Geometry is simple capsules/cylinders;
  collision geoms of the robot collide with the environment but not with each other
  (contype 1 / conaffinity 0; environment geoms use contype 0 / conaffinity 1).
-->
<mujoco model="iiwa14_mpic">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <default class="iiwa">
      <joint axis="0 0 1" damping="0.5"/>
      <motor gear="1"/>
      <geom type="capsule" contype="1" conaffinity="0" rgba="0.92 0.92 0.92 1" group="1"/>
      <site group="4" rgba="1 0 0 1" size="0.004"/>
      <!-- armature: reflected rotor inertia [kg m^2] -->
      <default class="j_big"><joint range="-2.96705972839 2.96705972839" armature="0.40"/><motor ctrlrange="-320 320" forcerange="-320 320"/></default>
      <default class="j2"><joint range="-2.09439510239 2.09439510239" armature="0.40"/><motor ctrlrange="-320 320" forcerange="-320 320"/></default>
      <default class="j3"><joint range="-2.96705972839 2.96705972839" armature="0.20"/><motor ctrlrange="-176 176" forcerange="-176 176"/></default>
      <default class="j4"><joint range="-2.09439510239 2.09439510239" armature="0.20"/><motor ctrlrange="-176 176" forcerange="-176 176"/></default>
      <default class="j5"><joint range="-2.96705972839 2.96705972839" armature="0.10"/><motor ctrlrange="-110 110" forcerange="-110 110"/></default>
      <default class="j6"><joint range="-2.09439510239 2.09439510239" armature="0.05"/><motor ctrlrange="-40 40" forcerange="-40 40"/></default>
      <default class="j7"><joint range="-3.05432619099 3.05432619099" armature="0.05"/><motor ctrlrange="-40 40" forcerange="-40 40"/></default>
      <default class="orange"><geom rgba="1 0.42 0.04 1"/></default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="iiwa">
      <inertial mass="5" pos="-0.1 0 0.07" diaginertia="0.05 0.06 0.03"/>
      <geom name="base_col" type="cylinder" size="0.11 0.0775" pos="0 0 0.0775"/>
      <body name="link1" pos="0 0 0.1575">
        <inertial mass="5.76" pos="0 -0.03 0.12" diaginertia="0.033 0.0333 0.0123"/>
        <joint name="joint1" class="j_big"/>
        <geom name="link1_col" size="0.075" fromto="0 0 0.03 0 -0.03 0.2025"/>
        <body name="link2" pos="0 0 0.2025" quat="0 0 1 1">
          <inertial mass="6.35" pos="0.0003 0.059 0.042" diaginertia="0.0305 0.0304 0.011"/>
          <joint name="joint2" class="j2"/>
          <geom name="link2_col" class="orange" size="0.075" fromto="0 0 0 0 0.17 0.03"/>
          <body name="link3" pos="0 0.2045 0" quat="0 0 1 1">
            <inertial mass="3.5" pos="0 0.03 0.13" diaginertia="0.025 0.0238 0.0076"/>
            <joint name="joint3" class="j3"/>
            <geom name="link3_col" size="0.07" fromto="0 0 0.03 0 0.03 0.2155"/>
            <body name="link4" pos="0 0 0.2155" quat="1 1 0 0">
              <inertial mass="3.5" pos="0 0.067 0.034" diaginertia="0.017 0.0164 0.006"/>
              <joint name="joint4" class="j4"/>
              <geom name="link4_col" class="orange" size="0.07" fromto="0 0 0 0 0.16 0.025"/>
              <body name="link5" pos="0 0.1845 0" quat="0 0 1 1">
                <inertial mass="3.5" pos="0.0001 0.021 0.076" diaginertia="0.01 0.0087 0.00449"/>
                <joint name="joint5" class="j5"/>
                <geom name="link5_col" size="0.06" fromto="0 0 0.03 0 0.05 0.18"/>
                <body name="link6" pos="0 0 0.2155" quat="1 1 0 0">
                  <inertial mass="1.8" pos="0 0.0006 0.0004" diaginertia="0.0049 0.0047 0.0036"/>
                  <joint name="joint6" class="j6"/>
                  <geom name="link6_col" class="orange" size="0.065" fromto="0 0 -0.03 0 0.03 0"/>
                  <body name="link7" pos="0 0.081 0" quat="0 0 1 1">
                    <inertial mass="1.2" pos="0 0 0.02" diaginertia="0.001 0.001 0.001"/>
                    <joint name="joint7" class="j7"/>
                    <geom name="link7_col" type="cylinder" size="0.045 0.0175" pos="0 0 0.0275" rgba="0.3 0.3 0.3 1"/>
                    <site name="flange" pos="0 0 0.045"/>
                    <!-- F/T sensor (Mini40-like) on the media flange, with the probe screwed on it.
                         MuJoCo's force/torque sensors on ft_site measure the interaction between this
                         body and link7, i.e. exactly what the real sensor measures.  Sensor and probe
                         are one rigid body (one level of fixed-body nesting keeps Pinocchio's MJCF
                         parser placing the sites correctly).  Inertial: Mini40 0.05 kg at z 0.0061
                         + probe 0.10 kg at z 0.0622, combined about the common centre of mass. -->
                    <body name="ft_sensor" pos="0 0 0.045">
                      <inertial mass="0.15" pos="0 0 0.0435" diaginertia="2.31e-4 2.31e-4 2.0e-5"/>
                      <geom name="ft_sensor_geom" type="cylinder" size="0.02 0.0061" pos="0 0 0.0061" rgba="0.6 0.6 0.65 1"/>
                      <site name="ft_site" pos="0 0 0.0122"/>
                      <geom name="probe_rod" type="cylinder" size="0.006 0.05" pos="0 0 0.0622" rgba="0.2 0.2 0.2 1"/>
                      <geom name="probe_ball" type="sphere" size="0.01" pos="0 0 0.1222" rgba="0.8 0.1 0.1 1"
                            condim="3" friction="0.1 0.005 0.0001"/>
                      <!-- end-effector frame: outer pole of the ball, z out of the tool -->
                      <site name="tip" pos="0 0 0.1322" size="0.003"/>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="motor1" joint="joint1" class="j_big"/>
    <motor name="motor2" joint="joint2" class="j2"/>
    <motor name="motor3" joint="joint3" class="j3"/>
    <motor name="motor4" joint="joint4" class="j4"/>
    <motor name="motor5" joint="joint5" class="j5"/>
    <motor name="motor6" joint="joint6" class="j6"/>
    <motor name="motor7" joint="joint7" class="j7"/>
  </actuator>

  <keyframe>
    <!-- tip pointing straight down (tip frame = Ry(pi)), 5 cm above the plane z = 0 at x = 0.55 m,
         elbow up; every joint well inside its range -->
    <key name="home" qpos="0 0.859548 0 -1.663838 0 0.618207 0"/>
  </keyframe>

  <sensor>
    <force name="ft_force" site="ft_site"/>
    <torque name="ft_torque" site="ft_site"/>
  </sensor>
</mujoco>
