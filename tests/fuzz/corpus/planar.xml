<mujoco model="planar">
  <worldbody>
    <geom type="plane" size="10 1 0.1" zaxis="0 0 1"/>
    <body name="torso" pos="0 0 1.2" xyaxes="1 0 0 0 1 0">
      <joint name="rootx" type="slide" axis="1 0 0" limited="false"/>
      <joint name="rootz" type="slide" axis="0 0 1" ref="1.2" limited="false"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false"/>
      <geom type="capsule" fromto="0 0 1.45 0 0 1.05" size="0.05" zaxis="0 0 1"/>
      <body name="thigh" pos="0 0 1.05">
        <joint name="hip" axis="0 -1 0" range="-150 0"/>
        <geom type="capsule" fromto="0 0 1.05 0 0 0.6" size="0.05"/>
        <body name="thigh_left" pos="0 0 1.05">
          <joint name="hip_l" axis="0 -1 0" range="-150 0"/>
          <geom type="capsule" fromto="0 0 1.05 0 0 0.6" size="0.04" rgba="0.7 0.3 0.6 1"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="hip" gear="100" ctrlrange="-1 1" ctrllimited="true"/>
    <motor joint="hip_l" gear="100" ctrlrange="-1 1" ctrllimited="true"/>
  </actuator>
</mujoco>
