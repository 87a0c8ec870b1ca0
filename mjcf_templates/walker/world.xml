<!-- nge task template: walker. A 2D creature (x-z plane) on a floor, moving along +x.
     Capsule limbs with one hinge about y each; contacts with the floor only. -->
<mujoco model="nge-walker">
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
    <body name="torso" pos="0 0 1.3">
      <joint name="rootz" type="slide" axis="0 0 1" limited="false" damping="0" armature="0"/>
      <joint name="rootx" type="slide" axis="1 0 0" limited="false" damping="0" armature="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false" damping="0" armature="0"/>
      <geom name="torso" type="capsule" fromto="0 0 0.3 0 0 -0.3" size="0.07"/>
    </body>
  </worldbody>
  <actuator/>
</mujoco>
