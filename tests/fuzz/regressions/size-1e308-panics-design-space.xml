<!-- An ordinary MuJoCo quadruped in the style of gym's Ant (written for nge): no nge markup, its own
     world and floor. Train it with the forward task along x, ending episodes on a fall (see
     docs/BENCHMARKS.md). -->
<mujoco model="ant">
  <compiler angle="degree"/>
  <option timestep="0.01"/>
  <default>
    <joint limited="true" damping="1" armature="1"/>
    <geom conaffinity="0" condim="3" density="5.0" friction="1 0.5 0.5" margin="0.01" rgba="0.8 0.6 0.4 1"/>
    <motor ctrllimited="true" ctrlrange="-1 1" gear="150"/>
  </default>
  <worldbody>
    <light directional="true" pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="40 40 40" conaffinity="1" rgba="0.8 0.9 0.8 1"/>
    <body name="torso" pos="0 0 0.75">
      <geom name="torso_geom" type="sphere" size="0.25"/>
      <worldbody>
    <geom type="plane" size="10 1 0.1" zaxis="0 0 1"/>
    <body name="torso" pos="0 0 1.2" xyaxes="1 0 0 0 1 0">
      <joint name="rootx" type="slide" axis="1 0 0" limited="false"/>
      <joint name="rootz" type="slide" axis="0 0 1" ref="1.2" limited="false"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false"/>
      <geom type="capsule" fromto="0 0 1.45 0 0 1.05" size="0.05" zaxis="0 0 1"/>
      <body name="thigh" pos="0 0 1.05">
        <joint name="hip" axis="0 -1 0" range="-150 0"/>
        
        <body name="thigh_left" pos="0 0 1.05">
          <joint name="hip_l" axis="0 -1 0" range="-150 0"/>
          <geom type="capsule" fromto="0 0 1.05 0 0 0.6" size="0.04" rgba="0.7 0.3 0.6 1"/>
        <joint name="hip" axis="0 1 0" range="-120 0"/></body>
      </body>
    </body>
  </worldbody><freejoint name="root"/>
      <body name="front_left_leg">
        <geom type="capsule" fromto="0 0 0 0.2 0.2 0" size="0.08"/>
        <body name="aux_1" pos="0.2 0.2 0">
          <joint name="hip_1" type="hinge" pos="0 0 0" axis="0 0 1" range="-30 30"/>
          <geom type="capsule" fromto="0 0 0 0.2 0.2 0" size="0.08"/>
          <body pos="0.2 0.2 0">
            <joint name="ankle_1" type="hinge" pos="0 0 0" axis="-1 1 0" range="30 70"/>
            <geom type="capsule" fromto="0 0 0 0.4 0.4 0" size="0.08"/>
          </body>
        </body>
      </body>
      <body name="front_right_leg">
        <geom type="capsule" fromto="0 0 0 -0.2 0.2 0" size="0.08"/>
        <body name="aux_2" pos="-0.2 0.2 0">
          <joint name="hip_2" type="hinge" pos="0 0 0" axis="0 0 1" range="-30 30"/>
          <geom type="capsule" fromto="0 0 0 -0.2 0.2 0" size="0.08"/>
          <body pos="-0.2 0.2 0">
            <joint name="ankle_2" type="hinge" pos="0 0 0" axis="1 1 0" range="-70 -30"/>
            <geom type="capsule" fromto="0 0 0 -0.4 0.4 0" size="0.08"/>
          </body>
        </body>
      </body>
      <body name="back_leg">
        <geom type="capsule" fromto="0 0 0 -0.2 -0.2 0" size="0.08"/>
        <body name="aux_3" pos="-0.2 -0.2 0">
          <joint name="hip_3" type="hinge" pos="0 0 0" axis="0 0 1" range="-30 30"/>
          <geom type="capsule" fromto="0 0 0 -0.2 -0.2 0" size="0.08"/>
          <body pos="-0.2 -0.2 0">
            <joint name="ankle_3" type="hinge" pos="0 0 0" axis="-1 1 0" range="-70 -30"/>
            <geom type="capsule" fromto="0 0 0 -0.4 -0.4 0" size="1e308"/>
          </body>
        </body>
      </body>
      <body name="right_back_leg">
        <geom type="capsule" fromto="0 0 0 0.2 -0.2 0" size="0.08"/>
        <body name="aux_4" pos="0.2 -0.2 0">
          <joint name="hip_4" type="hinge" pos="0 0 0" axis="0 0 1" range="-30 30"/>
          <geom type="capsule" fromto="0 0 0 0.2 -0.2 0" size="0.08"/>
          <body pos="0.2 -0.2 0">
            <joint name="ankle_4" type="hinge" pos="0 0 0" axis="1 1 0" range="30 70"/>
            <geom type="capsule" fromto="0 0 0 0.4 -0.4 0" size="0.08"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="hip_4"/><motor joint="ankle_4"/><motor joint="hip_1"/><motor joint="ankle_1"/>
    <motor joint="hip_2"/><motor joint="ankle_2"/><motor joint="hip_3"/><motor joint="ankle_3"/>
  </actuator>
</mujoco>
