<!-- nge reference walker: a 2D biped (x-z plane) in the walker task's world
     (mjcf_templates/walker): torso, thighs, legs and feet on hinges about y, driven by motors. -->
<mujoco model="nge-walker-reference">
  <compiler angle="degree"/>
  <option timestep="0.0025"/>
  <default>
    <joint type="hinge" limited="true" damping="0.1" armature="0.1"/>
    <geom type="capsule" contype="1" conaffinity="0" friction="0.7 0.1 0.1" density="300" rgba="0.8 0.6 0.4 1"/>
    <motor ctrlrange="-1 1" ctrllimited="true"/>
  </default>
  <visual>
    <headlight ambient="0.4 0.4 0.4"/>
  </visual>
  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="100 5 0.1" contype="1" conaffinity="1" rgba="0.3 0.35 0.4 1"/>
    <body name="torso" pos="0 0 1.32">
      <joint name="rootz" type="slide" axis="0 0 1" limited="false" damping="0" armature="0"/>
      <joint name="rootx" type="slide" axis="1 0 0" limited="false" damping="0" armature="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false" damping="0" armature="0"/>
      <geom name="torso" fromto="0 0 0.3 0 0 -0.3" size="0.07"/>
      <body name="right_thigh" pos="0 -0.05 -0.3">
        <joint name="right_hip" axis="0 1 0" range="-100 20"/>
        <geom name="right_thigh" fromto="0 0 0 0 0 -0.45" size="0.05"/>
        <body name="right_leg" pos="0 0 -0.45">
          <joint name="right_knee" axis="0 1 0" range="0 120"/>
          <geom name="right_leg" fromto="0 0 0 0 0 -0.5" size="0.04"/>
          <body name="right_foot" pos="0 0 -0.5">
            <joint name="right_ankle" axis="0 1 0" range="-45 45"/>
            <geom name="right_foot" fromto="0 0 0 0.2 0 0" size="0.06"/>
          </body>
        </body>
      </body>
      <body name="left_thigh" pos="0 0.05 -0.3">
        <joint name="left_hip" axis="0 1 0" range="-100 20"/>
        <geom name="left_thigh" fromto="0 0 0 0 0 -0.45" size="0.05"/>
        <body name="left_leg" pos="0 0 -0.45">
          <joint name="left_knee" axis="0 1 0" range="0 120"/>
          <geom name="left_leg" fromto="0 0 0 0 0 -0.5" size="0.04"/>
          <body name="left_foot" pos="0 0 -0.5">
            <joint name="left_ankle" axis="0 1 0" range="-45 45"/>
            <geom name="left_foot" fromto="0 0 0 0.2 0 0" size="0.06"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="right_hip" joint="right_hip" gear="35"/>
    <motor name="right_knee" joint="right_knee" gear="35"/>
    <motor name="right_ankle" joint="right_ankle" gear="30"/>
    <motor name="left_hip" joint="left_hip" gear="35"/>
    <motor name="left_knee" joint="left_knee" gear="35"/>
    <motor name="left_ankle" joint="left_ankle" gear="30"/>
  </actuator>
</mujoco>
