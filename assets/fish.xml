<!-- nge reference fish: a torso, two side fins and a tail, in the fish task's world
     (mjcf_templates/fish). Each limb is an ellipsoid on three hinges driven by position servos. -->
<mujoco model="nge-fish-reference">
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
      <!-- left fin -->
      <body name="fin_left" pos="-0.012 0.008 0">
        <joint name="fin_left_x" axis="1 0 0" range="-30 30"/>
        <joint name="fin_left_y" axis="0 1 0" range="-45 45"/>
        <joint name="fin_left_z" axis="0 0 1" range="-30 30"/>
        <geom name="fin_left" pos="-0.012 0 0" size="0.012 0.008 0.003"/>
      </body>
      <!-- right fin: the mirror image of the left -->
      <body name="fin_right" pos="0.012 0.008 0">
        <joint name="fin_right_x" axis="1 0 0" range="-30 30"/>
        <joint name="fin_right_y" axis="0 -1 0" range="-45 45"/>
        <joint name="fin_right_z" axis="0 0 -1" range="-30 30"/>
        <geom name="fin_right" pos="0.012 0 0" size="0.012 0.008 0.003"/>
      </body>
      <body name="tail" pos="0 -0.03 0">
        <joint name="tail_x" axis="1 0 0" range="-20 20"/>
        <joint name="tail_y" axis="0 1 0" range="-20 20"/>
        <joint name="tail_z" axis="0 0 1" range="-45 45"/>
        <geom name="tail" pos="0 -0.015 0" size="0.003 0.015 0.008"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <position name="fin_left_x" joint="fin_left_x"/>
    <position name="fin_left_y" joint="fin_left_y"/>
    <position name="fin_left_z" joint="fin_left_z"/>
    <position name="fin_right_x" joint="fin_right_x"/>
    <position name="fin_right_y" joint="fin_right_y"/>
    <position name="fin_right_z" joint="fin_right_z"/>
    <position name="tail_x" joint="tail_x"/>
    <position name="tail_y" joint="tail_y"/>
    <position name="tail_z" joint="tail_z"/>
  </actuator>
  <sensor>
    <velocimeter name="head_vel" site="head"/>
  </sensor>
</mujoco>
