<!-- nge task template: fish. A torso swimming in a dense fluid along +y; no gravity, no contacts.
     Limbs grow from the torso as ellipsoids with three hinges each (see design.toml). -->
<mujoco model="nge-fish">
  <compiler angle="degree"/>
  <option timestep="0.004" density="5000" viscosity="0.0001" gravity="0 0 0">
    <flag contact="disable" gravity="disable"/>
  </option>
  <default>
    <joint type="hinge" limited="true" damping="2e-5" armature="1e-5"/>
    <geom type="ellipsoid" density="1000" rgba="0.85 0.55 0.25 1"/>
    <position kp="5e-4" ctrlrange="-1 1" ctrllimited="true"/>
  </default>
  <visual>
    <headlight ambient="0.4 0.4 0.4"/>
  </visual>
  <worldbody>
    <light name="sun" pos="0 0 2" dir="0 0 -1" directional="true"/>
    <body name="torso" pos="0 0 0">
      <freejoint name="root"/>
      <geom name="torso" type="ellipsoid" size="0.012 0.03 0.01" rgba="0.9 0.7 0.3 1"/>
      <site name="head" pos="0 0.03 0" size="0.002"/>
    </body>
  </worldbody>
  <actuator/>
</mujoco>
