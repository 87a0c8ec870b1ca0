<!-- nge reference hopper: a 2D one-legged hopper (x-z plane) in the walker task's world
     (mjcf_templates/walker): torso, thigh, leg and foot on hinges about y, driven by motors. -->
<mujoco model="nge-hopper-reference">
  <compiler angle="degree"/>
  <option timestep="0.0025"/>
  <default>
    <joint type="hinge" limited="true" damping="0.1" armature="0.1"/>
    <geom type="capsule" contype="1" conaffinity="0" friction="0.9 0.1 0.1" density="300" rgba="0.8 0.6 0.4 1"/>
    <motor ctrlrange="-1 1" ctrllimited="true"/>
  </default>
  <visual>
    <headlight ambient="0.4 0.4 0.4"/>
  </visual>
  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="100 5 0.1" contype="1" conaffinity="1" rgba="0.3 0.35 0.4 1"/>
    <body name="torso" pos="0 0 1.25">
      <joint name="rootz" type="slide" axis="0 0 1" limited="false" damping="0" armature="0"/>
      <joint name="rootx" type="slide" axis="1 0 0" limited="false" damping="0" armature="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false" damping="0" armature="0"/>
      <geom name="torso" fromto="0 0 0.2 0 0 -0.2" size="0.05"/>
      <body name="thigh" pos="0 0 -0.2">
        <joint name="hip" axis="0 1 0" range="-120 0"/>
        <geom name="thigh" fromto="0 0 0 0 0 -0.45" size="0.05"/>
        <body name="leg" pos="0 0 -0.45">
          <joint name="knee" axis="0 1 0" range="0 120"/>
          <geom name="leg" fromto="0 0 0 0 0 -0.5" size="0.04"/>
          <body name="foot" pos="0 0 -0.5">
            <joint name="ankle" axis="0 1 0" range="-45 45"/>
            <geom name="foot" fromto="-0.13 0 0 0.26 0 0" size="0.06"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="hip" joint="hip" gear="40"/>
    <motor name="knee" joint="knee" gear="40"/>
    <motor name="ankle" joint="ankle" gear="30"/>
  </actuator>
</mujoco>
