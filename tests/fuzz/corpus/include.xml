<mujoco model="include">
  <include file="part.xml"/>
  <asset>
    <mesh name="tet" vertex="0 0 0  0.1 0 0  0 0.1 0  0 0 0.1"/>
    <texture name="grid" type="2d" builtin="checker" width="64" height="64" rgb1="0 0 0" rgb2="1 1 1"/>
    <material name="grid" texture="grid"/>
  </asset>
  <worldbody>
    <geom type="plane" size="3 3 0.1" material="grid"/>
    <frame pos="0 0 0.4" euler="0 0 0.3">
      <body name="root">
        <joint type="ball"/>
        <geom type="mesh" mesh="tet"/>
        <body name="arm" pos="0.1 0 0" quat="1 0 0 0">
          <joint name="elbow" axis="0 0 1"/>
          <geom type="cylinder" fromto="0 0 0 0.3 0 0" size="0.02"/>
        </body>
      </body>
    </frame>
    <body name="other" pos="1 0 0.2"><joint name="door" axis="0 0 1"/><geom type="box" size="0.1 0.1 0.1"/></body>
  </worldbody>
  <actuator><velocity joint="elbow" kv="2"/><motor joint="door"/></actuator>
</mujoco>
