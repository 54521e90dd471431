<!--
  Unitree A1-class quadruped for MJX (impl="jax"), written for jaxloco from the published A1
  parameters: legged_gym's resources/robots/a1/urdf/a1.urdf
  (https://github.com/leggedrobotics/legged_gym/blob/master/resources/robots/a1/urdf/a1.urdf);
  MuJoCo Menagerie's unitree_a1 (https://github.com/google-deepmind/mujoco_menagerie/tree/main/unitree_a1)
  has the same kinematic structure. No meshes: every geom is a primitive that MJX collides with a
  heightfield (sphere, capsule, box).

  Kinematics (matches jaxloco.kinematics.A1_GEOMETRY):
    trunk, hip joint (about x): {leg}_hip at (+-0.183, +-0.047, 0)
          thigh joint (about y): {leg}_thigh at (0, +-0.08505, 0) in the hip frame (- right, + left)
          calf joint (about y): {leg}_calf at (0, 0, -0.2) in the thigh frame
          foot sphere (r 0.02) and {leg}_foot_site at (0, 0, -0.2) in the calf frame.
    At zero joint angles thigh and calf hang straight down (-z).

  Masses (kg) are the URDF's: trunk 4.713, hip 0.696, thigh 1.013, calf 0.166, foot 0.06; total
  4.713 + 4 (0.696 + 1.013 + 0.166 + 0.06) = 12.453. The foot is welded to the calf in the URDF, so
  here its mass is merged into the calf body (0.226 kg), saving four bodies.
  Inertias are diagonal, each body taken as a uniform solid at its geometric centre (the URDF's own
  centres of mass and off-diagonal terms are not used; the CoM-shift randomization covers the rest):
    trunk  box 0.267 x 0.194 x 0.114, CoM at the origin:  I = m/12 (b^2 + c^2), ...
    hip    cylinder r 0.046, length 0.04, axis y (the URDF's commented-out collision cylinder):
           Ixx = Izz = m (3 r^2 + h^2) / 12, Iyy = m r^2 / 2
    thigh  box 0.034 (x) x 0.0245 (y) x 0.2 (z) (the URDF collision box), centre (0, 0, -0.1)
    calf   box 0.016 x 0.016 x 0.2, centre (0, 0, -0.1), plus the foot: solid sphere r 0.02,
           0.06 kg, I = 2/5 m r^2 = 9.6e-6, at (0, 0, -0.2); combined by the parallel-axis rule:
           mass 0.226, CoM (0, 0, -0.126549), Ixx = Iyy = 1.00718e-3, Izz = 1.66827e-5.
  Joint armature 0.01 kg m^2 (reflected rotor inertia of a geared leg motor, as Playground's Go1;
  the URDF has none): it keeps the explicit PD law (Kp 40, Kd 1) stable at dt = 5 ms on the light
  calf. No joint damping or friction loss: the PD law computed in JAX is the only joint force.

  Actuators: <motor> (torque, gear 1) with ctrlrange = the URDF effort limits 20 / 55 / 55 N m
  (hip / thigh / calf). Unitree's own A1 description states 33.5 N m; jaxloco.robot.RobotConfig
  carries these limits and build_model writes them over the values here.

  Collision geoms (class "collision"): foot spheres (r 0.02); thigh capsules (r 0.015, 0.17 m
  long) and calf capsules (r 0.01, 0.16 m, ending 3 cm above the foot centre so that a foot
  contact is never a calf contact); the trunk box; and cheap sphere stand-ins for the legs, a knee
  sphere (r 0.025 at the calf joint) and a shin sphere (r 0.015 mid-calf), off by default. Robot
  geoms have contype 0 and conaffinity 1; the terrain geom that jaxloco.robot.build_model adds has
  contype 1 and conaffinity 0, so only robot-terrain pairs exist (no self-collision).
  build_model sets conaffinity 0 on the geoms that its terrain_collision option leaves out.
  Contacts have condim 3 (normal + 2D friction), friction 1.

  Solver: Newton, 1 iteration, 5 line-search iterations, pyramidal cone, Euler integrator with
  eulerdamp off (there is no joint damping to treat implicitly), as MuJoCo Playground's
  MJX quadrupeds. The policy runs at 50 Hz: the environment does 4 steps of 5 ms.
-->
<mujoco model="a1">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.005" integrator="Euler" solver="Newton" iterations="1" ls_iterations="5"
          cone="pyramidal">
    <flag eulerdamp="disable"/>
  </option>

  <default>
    <default class="a1">
      <joint armature="0.01" damping="0" frictionloss="0"/>
      <geom contype="0" conaffinity="0" condim="3" friction="1 0.005 0.0001" group="2"/>
      <motor gear="1" ctrllimited="true"/>
      <default class="hip">
        <joint axis="1 0 0" range="-0.802851455917 0.802851455917"/>
        <motor ctrlrange="-20 20"/>
      </default>
      <default class="thigh">
        <joint axis="0 1 0" range="-1.0471975512 4.18879020479"/>
        <motor ctrlrange="-55 55"/>
      </default>
      <default class="calf">
        <joint axis="0 1 0" range="-2.69653369433 -0.916297857297"/>
        <motor ctrlrange="-55 55"/>
      </default>
      <default class="collision">
        <geom contype="0" conaffinity="1" group="3" rgba="0.3 0.3 0.35 1"/>
        <default class="thigh_capsule">
          <geom type="capsule" size="0.015" fromto="0 0 -0.015 0 0 -0.185"/>
        </default>
        <default class="calf_capsule">
          <geom type="capsule" size="0.01" fromto="0 0 -0.01 0 0 -0.17"/>
        </default>
        <default class="knee_sphere">
          <geom type="sphere" size="0.025" pos="0 0 0" conaffinity="0"/>
        </default>
        <default class="shin_sphere">
          <geom type="sphere" size="0.015" pos="0 0 -0.1" conaffinity="0"/>
        </default>
        <default class="foot">
          <geom type="sphere" size="0.02" pos="0 0 -0.2" rgba="0.1 0.1 0.1 1"/>
        </default>
      </default>
      <default class="hip_visual">
        <geom type="capsule" size="0.046 0.02" quat="0.7071068 0.7071068 0 0"
              rgba="0.2 0.2 0.25 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="trunk" pos="0 0 0.42" childclass="a1">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="4.713" diaginertia="0.019885718 0.033102934 0.042780294"/>
      <geom name="trunk" class="collision" type="box" size="0.1335 0.097 0.057"
            rgba="0.8 0.5 0.2 1"/>
      <site name="imu" pos="0 0 0" size="0.01"/>

      <body name="FR_hip" pos="0.183 -0.047 0">
        <inertial pos="0 0 0" mass="0.696" diaginertia="0.000460984 0.000736368 0.000460984"/>
        <joint name="FR_hip_joint" class="hip"/>
        <geom name="FR_hip" class="hip_visual"/>
        <body name="FR_thigh" pos="0 -0.08505 0">
          <inertial pos="0 0 -0.1" mass="1.013" diaginertia="0.003427338 0.003474252 0.000148257"/>
          <joint name="FR_thigh_joint" class="thigh"/>
          <geom name="FR_thigh" class="thigh_capsule"/>
          <body name="FR_calf" pos="0 0 -0.2">
            <inertial pos="0 0 -0.126549" mass="0.226"
                      diaginertia="0.00100718 0.00100718 0.0000166827"/>
            <joint name="FR_calf_joint" class="calf"/>
            <geom name="FR_calf" class="calf_capsule"/>
            <geom name="FR_knee" class="knee_sphere"/>
            <geom name="FR_shin" class="shin_sphere"/>
            <geom name="FR_foot" class="foot"/>
            <site name="FR_foot_site" pos="0 0 -0.2" size="0.005"/>
          </body>
        </body>
      </body>

      <body name="FL_hip" pos="0.183 0.047 0">
        <inertial pos="0 0 0" mass="0.696" diaginertia="0.000460984 0.000736368 0.000460984"/>
        <joint name="FL_hip_joint" class="hip"/>
        <geom name="FL_hip" class="hip_visual"/>
        <body name="FL_thigh" pos="0 0.08505 0">
          <inertial pos="0 0 -0.1" mass="1.013" diaginertia="0.003427338 0.003474252 0.000148257"/>
          <joint name="FL_thigh_joint" class="thigh"/>
          <geom name="FL_thigh" class="thigh_capsule"/>
          <body name="FL_calf" pos="0 0 -0.2">
            <inertial pos="0 0 -0.126549" mass="0.226"
                      diaginertia="0.00100718 0.00100718 0.0000166827"/>
            <joint name="FL_calf_joint" class="calf"/>
            <geom name="FL_calf" class="calf_capsule"/>
            <geom name="FL_knee" class="knee_sphere"/>
            <geom name="FL_shin" class="shin_sphere"/>
            <geom name="FL_foot" class="foot"/>
            <site name="FL_foot_site" pos="0 0 -0.2" size="0.005"/>
          </body>
        </body>
      </body>

      <body name="RR_hip" pos="-0.183 -0.047 0">
        <inertial pos="0 0 0" mass="0.696" diaginertia="0.000460984 0.000736368 0.000460984"/>
        <joint name="RR_hip_joint" class="hip"/>
        <geom name="RR_hip" class="hip_visual"/>
        <body name="RR_thigh" pos="0 -0.08505 0">
          <inertial pos="0 0 -0.1" mass="1.013" diaginertia="0.003427338 0.003474252 0.000148257"/>
          <joint name="RR_thigh_joint" class="thigh"/>
          <geom name="RR_thigh" class="thigh_capsule"/>
          <body name="RR_calf" pos="0 0 -0.2">
            <inertial pos="0 0 -0.126549" mass="0.226"
                      diaginertia="0.00100718 0.00100718 0.0000166827"/>
            <joint name="RR_calf_joint" class="calf"/>
            <geom name="RR_calf" class="calf_capsule"/>
            <geom name="RR_knee" class="knee_sphere"/>
            <geom name="RR_shin" class="shin_sphere"/>
            <geom name="RR_foot" class="foot"/>
            <site name="RR_foot_site" pos="0 0 -0.2" size="0.005"/>
          </body>
        </body>
      </body>

      <body name="RL_hip" pos="-0.183 0.047 0">
        <inertial pos="0 0 0" mass="0.696" diaginertia="0.000460984 0.000736368 0.000460984"/>
        <joint name="RL_hip_joint" class="hip"/>
        <geom name="RL_hip" class="hip_visual"/>
        <body name="RL_thigh" pos="0 0.08505 0">
          <inertial pos="0 0 -0.1" mass="1.013" diaginertia="0.003427338 0.003474252 0.000148257"/>
          <joint name="RL_thigh_joint" class="thigh"/>
          <geom name="RL_thigh" class="thigh_capsule"/>
          <body name="RL_calf" pos="0 0 -0.2">
            <inertial pos="0 0 -0.126549" mass="0.226"
                      diaginertia="0.00100718 0.00100718 0.0000166827"/>
            <joint name="RL_calf_joint" class="calf"/>
            <geom name="RL_calf" class="calf_capsule"/>
            <geom name="RL_knee" class="knee_sphere"/>
            <geom name="RL_shin" class="shin_sphere"/>
            <geom name="RL_foot" class="foot"/>
            <site name="RL_foot_site" pos="0 0 -0.2" size="0.005"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="FR_hip" joint="FR_hip_joint" class="hip"/>
    <motor name="FR_thigh" joint="FR_thigh_joint" class="thigh"/>
    <motor name="FR_calf" joint="FR_calf_joint" class="calf"/>
    <motor name="FL_hip" joint="FL_hip_joint" class="hip"/>
    <motor name="FL_thigh" joint="FL_thigh_joint" class="thigh"/>
    <motor name="FL_calf" joint="FL_calf_joint" class="calf"/>
    <motor name="RR_hip" joint="RR_hip_joint" class="hip"/>
    <motor name="RR_thigh" joint="RR_thigh_joint" class="thigh"/>
    <motor name="RR_calf" joint="RR_calf_joint" class="calf"/>
    <motor name="RL_hip" joint="RL_hip_joint" class="hip"/>
    <motor name="RL_thigh" joint="RL_thigh_joint" class="thigh"/>
    <motor name="RL_calf" joint="RL_calf_joint" class="calf"/>
  </actuator>
</mujoco>
