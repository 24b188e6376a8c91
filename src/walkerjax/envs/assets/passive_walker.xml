<!-- Planar compass-gait walker on a virtual 11.5 degree ramp (gravity tilted by 0.2 rad about y).
     Torso sphere on slide-x / slide-z / pitch; the left thigh is fixed to the torso, the right thigh
     swings on the hip hinge; each leg ends in a prismatic knee (leg-length actuator) with a sphere foot.
     Only the feet collide with the floor. -->
<mujoco model="passive_walker">
  <compiler angle="radian" autolimits="true"/>
  <!-- gravity = 9.81 * (sin 0.2, 0, -cos 0.2); solver settings: see walkerjax.envs.passive_walker -->
  <option timestep="0.001" gravity="1.94894614 0 -9.61445313" iterations="4" ls_iterations="8">
    <flag eulerdamp="disable"/>
  </option>
  <visual><global offwidth="640" offheight="480"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".25 .3 .35" rgb2=".35 .4 .45" width="256" height="256"/>
    <material name="grid" texture="grid" texrepeat="40 40" reflectance="0.1"/>
    <material name="body" rgba="0.85 0.55 0.25 1"/>
    <material name="leg_l" rgba="0.25 0.55 0.85 1"/>
    <material name="leg_r" rgba="0.85 0.3 0.3 1"/>
  </asset>
  <default>
    <geom contype="0" conaffinity="0" condim="3" friction="1 0.005 0.0001"/>
  </default>
  <worldbody>
    <light pos="0 -3 4" dir="0 1 -1" directional="true"/>
    <geom name="floor" type="plane" size="200 2 0.1" material="grid" contype="1" conaffinity="0"/>
    <body name="torso" pos="0 0 1.3">
      <camera name="side" mode="trackcom" pos="0 -4 0" xyaxes="1 0 0 0 0 1"/>
      <joint name="slide_x" type="slide" axis="1 0 0"/>
      <joint name="slide_z" type="slide" axis="0 0 1"/>
      <joint name="pitch" type="hinge" axis="0 1 0"/>
      <geom name="torso" type="sphere" size="0.1" mass="5" material="body"/>
      <body name="left_leg" pos="0 -0.125 -0.5">
        <geom name="left_thigh" type="capsule" size="0.05 0.5" mass="1" material="leg_l"/>
        <body name="left_foot" pos="0 0 -0.75">
          <joint name="left_knee" type="slide" pos="0 0 0.25" axis="0 0 -1" range="-0.3 0.3"/>
          <geom name="left_shin" type="capsule" fromto="0 0 0 0 0 0.5" size="0.02" mass="0" material="leg_l"/>
          <geom name="left_foot" type="sphere" size="0.05" mass="0.1" conaffinity="1" material="leg_l"/>
        </body>
      </body>
      <body name="right_leg" pos="0 0.125 -0.5">
        <joint name="hip" type="hinge" pos="0 0 0.5" axis="0 -1 0"/>
        <geom name="right_thigh" type="capsule" size="0.05 0.5" mass="1" material="leg_r"/>
        <body name="right_foot" pos="0 0 -0.75">
          <joint name="right_knee" type="slide" pos="0 0 0.25" axis="0 0 -1" range="-0.3 0.3"/>
          <geom name="right_shin" type="capsule" fromto="0 0 0 0 0 0.5" size="0.02" mass="0" material="leg_r"/>
          <geom name="right_foot" type="sphere" size="0.05" mass="0.1" conaffinity="1" material="leg_r"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="hip" joint="hip" kp="5" kv="1" ctrlrange="-0.5 0.5"/>
    <position name="left_knee" joint="left_knee" kp="1000" kv="100" ctrlrange="-0.3 0.3"/>
    <position name="right_knee" joint="right_knee" kp="1000" kv="100" ctrlrange="-0.3 0.3"/>
  </actuator>
</mujoco>
