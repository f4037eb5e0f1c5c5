<!-- TurtleBot3 Burger-like differential-drive robot (dimensions and masses from the TurtleBot3
     Burger spec sheet: wheel radius 0.033 m, separation 0.160 m, footprint 178 x 138 mm,
     ~1 kg). The body frame sits at the midpoint of the wheel axle; x points forward.

     Sources of the physical numbers, each also given where it is set:
     [spec]  ROBOTIS TurtleBot3 Burger specifications (e-Manual; /work/shared/REFERENCE.md):
             wheel radius 0.033 m, separation 0.160 m, 138 x 178 x 192 mm, ~1 kg, LDS-01 scan
             origin at (-0.032, 0, 0.171) m.
     [urdf]  turtlebot3_description's turtlebot3_burger.urdf (the Gazebo model): base_link 0.8257 kg,
             each wheel 0.0285 kg (a 0.033 x 0.018 m cylinder), base_scan 0.114 kg; base_link
             inertia diag (2.21, 2.12, 2.01)e-3 kg m^2.
     [xl430] ROBOTIS XL430-W250 (the Burger's wheel servo) specifications (e-Manual): gear ratio
             258.5:1, stall torque 1.4 N m and no-load speed 57 rpm (6.0 rad/s) at 11.1 V; its
             velocity mode is a PI loop (Velocity P/I Gain).
     [chosen] a modelling choice, with the reason beside it. No number here was measured on a robot.
     Inertias are not written: MuJoCo derives them from each geom's mass and shape (uniform
     density). The base's comes out diag (3.8, 3.5, 2.9)e-3 kg m^2 (chassis box and caster),
     1.4-1.7x the [urdf] tensor: kept, since turning is limited by the wheel torque cap and the
     armature (which dominate the robot's effective inertia), not by the body's inertia.
     This file is navjax's single source of the robot's geometry (navjax/robot/model.py lists the
     parts it reads: base, wheel_left/right hinges and velocity actuators, chassis, lidar site).
     navjax's world builder adds the lidar rays (sites + rangefinders), the arena and the
     obstacles around this file, and swaps the free joint for planar joints in the
     `kinematic` dynamics. -->
<mujoco model="turtlebot3_burger">
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="burger">
      <!-- Contacts come only from the explicit <pair> list the world builder writes. -->
      <!-- Wheel: a sphere [chosen: one contact point with the floor at any tilt, where the real
           0.018 m wide tyre is a cylinder], radius 0.033 m [spec], 0.0285 kg [urdf].
           friction 1.0 [chosen: rubber on a hard floor, about 1; the servo's 0.04 N m torque cap
           pushes at most 1.2 N, about 0.4 of the 3.3 N each wheel carries, so any coefficient
           above 0.4 gives the same rolling],
           torsional 0.005 and rolling 0.0001 [chosen: small, so spinning in place and rolling
           lose little]. -->
      <geom contype="0" conaffinity="0" material="burger_body"/>
      <default class="wheel">
        <!-- solimp 0.99: a stiff tyre. MuJoCo keeps a contact's time constant at least twice the
             timestep, so at a 0.04 s timestep the default impedance (0.9-0.95) would let the
             sphere sink 2.8 mm into the floor and roll on a 8 % smaller radius; at 0.99 it sinks
             0.6 mm there and 0.24 mm at navjax's 0.025 s (0.04 mm at the 1 ms of the converged
             reference, navjax/robot/reference.py).
             [chosen: for the coarse step, not from a tyre measurement; solref is MuJoCo's default
             0.02 s, 1.] The contact pairs the world builder writes take solimp/solref from these geoms. -->
        <geom type="sphere" size="0.033" mass="0.0285" condim="3" friction="1.0 0.005 0.0001"
              solimp="0.99 0.99 0.001" material="burger_wheel"/>
        <!-- armature: rotor inertia reflected through the servo gearbox (258.5:1 [xl430]):
             a 1.5e-8 kg m^2 rotor gives 1e-3 kg m^2 at the wheel. [chosen: the rotor inertia is
             not in the datasheet; 1.5e-8 kg m^2 is a plausible value for a motor of that size,
             picked so that timestep * kv / wheel inertia stays below 1 up to a 0.04 s step (the
             actuator comment below), not measured.]
             damping: the gearbox's viscous friction, which the real servo's speed loop hides;
             kept small because with the P-only velocity servo below it costs a steady-state
             speed error of damping / (kv + damping), here 0.4 %. [chosen, not measured] -->
        <joint type="hinge" axis="0 1 0" armature="0.001" damping="0.0001"/>
      </default>
    </default>
  </default>

  <asset>
    <material name="burger_body" rgba="0.2 0.2 0.22 1"/>
    <material name="burger_wheel" rgba="0.05 0.05 0.05 1"/>
    <material name="burger_lidar" rgba="0.1 0.4 0.8 1"/>
  </asset>

  <worldbody>
    <body name="base" pos="0 0 0.033" childclass="burger">
      <freejoint name="root"/>
      <!-- Chassis: 178 mm long, 138 mm wide [spec], 10..160 mm above the floor [chosen: with the
           lidar housing on top the robot is 181 mm tall; the spec's overall height is 192 mm], centred 32 mm behind the axle [urdf: base_link's visual and collision origin].
           0.826 kg [urdf: base_link]. -->
      <geom name="chassis" type="box" pos="-0.032 0 0.052" size="0.089 0.069 0.075" mass="0.826"/>
      <!-- Ball caster under the rear of the chassis; frictionless (condim 1) so that it never
           fights a turn. Position, 15 mm radius and 5 g [chosen: the real caster is a small ball
           under the rear plate; its bottom is level with the tyres' bottoms]; solimp as the tyres'. -->
      <geom name="caster" type="sphere" pos="-0.090 0 -0.018" size="0.015" mass="0.005" condim="1"
            solimp="0.99 0.99 0.001"/>
      <site name="imu" pos="-0.032 0 0.068" size="0.01"/>
      <body name="lidar" pos="-0.032 0 0.138">
        <!-- LDS-01: 0.114 kg [urdf: base_scan], scan plane 0.171 m above the floor [spec];
             housing 70 x 70 x 20 mm [chosen]. -->
        <geom name="lidar_housing" type="box" size="0.035 0.035 0.01" mass="0.114" material="burger_lidar"/>
        <!-- The scan origin: navjax reads the scan plane's height and offset from this site. -->
        <site name="lidar" size="0.01"/>
      </body>
      <body name="wheel_left" pos="0 0.080 0">
        <joint name="wheel_left" class="wheel"/>
        <geom name="wheel_left" class="wheel"/>
      </body>
      <body name="wheel_right" pos="0 -0.080 0">
        <joint name="wheel_right" class="wheel"/>
        <geom name="wheel_right" class="wheel"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- Velocity servos on the wheels; forcerange caps the wheel torque so that the acceleration
         (at most 2 x 0.04 N m / 0.033 m over the robot's mass plus the armature's reflected
         1.8 kg: about 0.85 m/s^2) stays well below the 3.3 m/s^2 at which braking would tip the
         robot over its caster-less front, as the TurtleBot3 firmware's velocity profile does.
         kv: as stiff as the explicit (Euler) integration allows with margin: timestep * kv over
         the wheel's own inertia (armature + wheel, 1.01e-3 kg m^2) is 0.62 at navjax's 0.025 s
         timestep (0.99 at 0.04 s), below 1 (no overshoot) even for a wheel off the ground, and
         about half that while it rolls.
         Load (turning) costs load / kv of wheel speed: under 5 % of the commanded speeds.
         kv 0.025 N m s/rad [chosen: for the explicit step, as above; not the real servo's gain,
         whose PI loop [xl430] holds the speed with no steady-state error]. forcerange 0.04 N m
         [chosen: the acceleration cap above; 3 % of the XL430's 1.4 N m stall torque].
         No ctrlrange: the commands ask for up to (0.22 + 2 x 0.08) / 0.033 = 11.5 rad/s, more than
         the XL430's 6.0 rad/s no-load speed [xl430]; the real Burger cannot turn at 2 rad/s while
         driving at 0.22 m/s. -->
    <velocity name="wheel_left" joint="wheel_left" kv="0.025" forcerange="-0.04 0.04"/>
    <velocity name="wheel_right" joint="wheel_right" kv="0.025" forcerange="-0.04 0.04"/>
  </actuator>
</mujoco>
