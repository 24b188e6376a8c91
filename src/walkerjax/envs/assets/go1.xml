<!-- Unitree Go1 from primitive geoms, for MJX. Masses, centres of mass, inertias, link offsets and
     joint ranges are the robot's published values (as in mujoco_menagerie/unitree_go1); the meshes
     are replaced by boxes, spheres and capsules. Only the four foot spheres collide, with the floor
     plane (feet contype 0 / conaffinity 1, floor contype 1 / conaffinity 0): four contact pairs.
     Leg order FR, FL, RR, RL; per leg: abduction (hip_joint, axis x), hip pitch (thigh_joint, axis y),
     knee (calf_joint, axis y). Actuators: position servos kp 80 (force limits 23.7 / 35.55 N m), with
     joint damping 3 as the D term; solver and gain choices are documented in walkerjax.envs.go1. -->
<mujoco model="go1">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="Euler" cone="pyramidal" solver="Newton"
          iterations="3" ls_iterations="6">
    <flag eulerdamp="disable"/>
  </option>
  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".25 .3 .35" rgb2=".35 .4 .45" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="60 60" reflectance="0.1"/>
    <!-- also keeps nmat > 0: mjx.ray fails at trace time on a model without materials (3.17) -->
    <material name="dark" rgba="0.15 0.15 0.17 1"/>
    <material name="grey" rgba="0.55 0.55 0.6 1"/>
    <material name="foot" rgba="0.1 0.1 0.1 1"/>
  </asset>

  <default>
    <default class="go1">
      <geom contype="0" conaffinity="0" condim="1" material="dark"/>
      <joint axis="0 1 0" damping="3" armature="0.01" frictionloss="0.05"/>
      <position kp="80" forcerange="-23.7 23.7" inheritrange="1"/>
      <default class="abduction">
        <joint axis="1 0 0" range="-0.863 0.863"/>
      </default>
      <default class="hip">
        <joint range="-0.686 4.501"/>
      </default>
      <default class="knee">
        <joint range="-2.818 -0.888"/>
        <position forcerange="-35.55 35.55"/>
      </default>
      <default class="hip_link">
        <geom type="sphere" size="0.042" material="grey"/>
      </default>
      <default class="thigh_link">
        <geom type="capsule" size="0.022" fromto="0 0 0 0 0 -0.213"/>
      </default>
      <default class="calf_link">
        <geom type="capsule" size="0.012" fromto="0 0 0 0 0 -0.19" material="grey"/>
      </default>
      <default class="foot">
        <geom type="sphere" size="0.023" pos="0 0 -0.213" conaffinity="1" condim="3" material="foot"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true" diffuse="0.6 0.6 0.6"/>
    <geom name="floor" type="plane" size="50 50 0.1" material="grid" contype="1" conaffinity="0"
          condim="3" priority="1" friction="1.0 0.005 0.0001"/>
    <body name="trunk" pos="0 0 0.30" childclass="go1">
      <camera name="track" mode="trackcom" pos="0 -1.2 0.35" xyaxes="1 0 0 0 0.3 1"/>
      <light name="spot" mode="trackcom" pos="0 0 3" dir="0 0 -1" diffuse="0.5 0.5 0.5"/>
      <inertial pos="0.0223 0.002 -0.0005" quat="-0.00342088 0.705204 0.000106698 0.708996" mass="5.204"
                diaginertia="0.0716565 0.0630105 0.0168101"/>
      <freejoint name="root"/>
      <geom name="trunk" type="box" size="0.135 0.06 0.055"/>
      <geom name="head" type="box" pos="0.2 0 0.005" size="0.04 0.045 0.04" material="grey"/>
      <site name="imu" pos="0 0 0" size="0.01"/>

      <body name="FR_hip" pos="0.1881 -0.04675 0">
        <inertial pos="-0.0049166 0.00762615 -8.865e-05" quat="0.507341 0.514169 0.495027 0.482891" mass="0.68"
                  diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="FR_hip_joint" class="abduction"/>
        <geom class="hip_link" pos="0 -0.045 0"/>
        <body name="FR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.00304722 0.019315 -0.0305004" quat="0.65243 -0.0272313 0.0775126 0.753383" mass="1.009"
                    diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="FR_thigh_joint" class="hip"/>
          <geom class="thigh_link"/>
          <body name="FR_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
                      mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="FR_calf_joint" class="knee"/>
            <geom class="calf_link"/>
            <geom name="FR_foot" class="foot"/>
            <site name="FR_foot" pos="0 0 -0.213" size="0.005"/>
          </body>
        </body>
      </body>

      <body name="FL_hip" pos="0.1881 0.04675 0">
        <inertial pos="-0.0049166 -0.00762615 -8.865e-05" quat="0.482891 0.495027 0.514169 0.507341" mass="0.68"
                  diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="FL_hip_joint" class="abduction"/>
        <geom class="hip_link" pos="0 0.045 0"/>
        <body name="FL_thigh" pos="0 0.08 0">
          <inertial pos="-0.00304722 -0.019315 -0.0305004" quat="0.753383 0.0775126 -0.0272313 0.65243" mass="1.009"
                    diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="FL_thigh_joint" class="hip"/>
          <geom class="thigh_link"/>
          <body name="FL_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
                      mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="FL_calf_joint" class="knee"/>
            <geom class="calf_link"/>
            <geom name="FL_foot" class="foot"/>
            <site name="FL_foot" pos="0 0 -0.213" size="0.005"/>
          </body>
        </body>
      </body>

      <body name="RR_hip" pos="-0.1881 -0.04675 0">
        <inertial pos="0.0049166 0.00762615 -8.865e-05" quat="0.495027 0.482891 0.507341 0.514169" mass="0.68"
                  diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="RR_hip_joint" class="abduction"/>
        <geom class="hip_link" pos="0 -0.045 0"/>
        <body name="RR_thigh" pos="0 -0.08 0">
          <inertial pos="-0.00304722 0.019315 -0.0305004" quat="0.65243 -0.0272313 0.0775126 0.753383" mass="1.009"
                    diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="RR_thigh_joint" class="hip"/>
          <geom class="thigh_link"/>
          <body name="RR_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
                      mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="RR_calf_joint" class="knee"/>
            <geom class="calf_link"/>
            <geom name="RR_foot" class="foot"/>
            <site name="RR_foot" pos="0 0 -0.213" size="0.005"/>
          </body>
        </body>
      </body>

      <body name="RL_hip" pos="-0.1881 0.04675 0">
        <inertial pos="0.0049166 -0.00762615 -8.865e-05" quat="0.514169 0.507341 0.482891 0.495027" mass="0.68"
                  diaginertia="0.000734064 0.000468438 0.000398719"/>
        <joint name="RL_hip_joint" class="abduction"/>
        <geom class="hip_link" pos="0 0.045 0"/>
        <body name="RL_thigh" pos="0 0.08 0">
          <inertial pos="-0.00304722 -0.019315 -0.0305004" quat="0.753383 0.0775126 -0.0272313 0.65243" mass="1.009"
                    diaginertia="0.00478717 0.00460903 0.000709268"/>
          <joint name="RL_thigh_joint" class="hip"/>
          <geom class="thigh_link"/>
          <body name="RL_calf" pos="0 0 -0.213">
            <inertial pos="0.00429862 0.000976676 -0.146197" quat="0.691246 0.00357467 0.00511118 0.722592"
                      mass="0.195862" diaginertia="0.00149767 0.00148468 3.58427e-05"/>
            <joint name="RL_calf_joint" class="knee"/>
            <geom class="calf_link"/>
            <geom name="RL_foot" class="foot"/>
            <site name="RL_foot" pos="0 0 -0.213" size="0.005"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="FR_hip" joint="FR_hip_joint" class="abduction"/>
    <position name="FR_thigh" joint="FR_thigh_joint" class="hip"/>
    <position name="FR_calf" joint="FR_calf_joint" class="knee"/>
    <position name="FL_hip" joint="FL_hip_joint" class="abduction"/>
    <position name="FL_thigh" joint="FL_thigh_joint" class="hip"/>
    <position name="FL_calf" joint="FL_calf_joint" class="knee"/>
    <position name="RR_hip" joint="RR_hip_joint" class="abduction"/>
    <position name="RR_thigh" joint="RR_thigh_joint" class="hip"/>
    <position name="RR_calf" joint="RR_calf_joint" class="knee"/>
    <position name="RL_hip" joint="RL_hip_joint" class="abduction"/>
    <position name="RL_thigh" joint="RL_thigh_joint" class="hip"/>
    <position name="RL_calf" joint="RL_calf_joint" class="knee"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0 0.30 1 0 0 0 0 0.9 -1.8 0 0.9 -1.8 0 0.9 -1.8 0 0.9 -1.8"
         ctrl="0 0.9 -1.8 0 0.9 -1.8 0 0.9 -1.8 0 0.9 -1.8"/>
  </keyframe>
</mujoco>
