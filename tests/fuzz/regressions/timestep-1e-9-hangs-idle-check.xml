<!-- nge reference cheetah: a 2D quadruped-like runner (x-z plane) in the cheetah task's world
     (mjcf_templates/cheetah): a horizontal torso with a head, a back and a front leg of three
     segments each, hinges about y, motors; self-collision on. -->
<mujoco model="nge-cheetah-reference">
  <compiler angle="degree"/>
  <option timestep="1e-9"/>
  <default>
    <joint type="hinge" limited="true" damping="0.1" armature="0.1"/>
    <geom type="capsule" contype="1" conaffinity="1" friction="0.7 0.1 0.1" density="300" rgba="0.8 0.6 0.4 1"/>
    <motor ctrlrange="-1 1" ctrllimited="true"/>
  </default>
  <visual>
    <headlight ambient="0.4 0.4 0.4"/>
  </visual>
  <worldbody>
    <light name="sun" pos="0 0 4" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="100 5 0.1" contype="1" conaffinity="1" rgba="0.3 0.35 0.4 1"/>
    <body name="torso" pos="0 0 0.75">
      <joint name="rootz" type="slide" axis="0 0 1" limited="false" damping="0" armature="0"/>
      <joint name="rootx" type="slide" axis="1 0 0" limited="false" damping="0" armature="0"/>
      <joint name="rooty" type="hinge" axis="0 1 0" limited="false" damping="0" armature="0"/>
      <geom name="torso" fromto="-0.5 0 0 0.5 0 0" size="0.046"/>
      <geom name="head" fromto="0.5 0 0 0.6 0 0.1" size="0.046"/>
      <body name="bthigh" pos="-0.5 0 0">
        <joint name="bthigh" range="-30 60" axis="0 1 0"/>
        <geom name="bthigh" fromto="0 0 0 0.1 0 -0.26" size="0.046"/>
        <body name="bshin" pos="0.1 0 -0.26">
          <joint name="bshin" range="-45 45" axis="0 1 0"/>
          <geom name="bshin" fromto="0 0 0 -0.14 0 -0.2" size="0.046"/>
          <body name="bfoot" pos="-0.14 0 -0.2">
            <joint name="bfoot" range="-45 45" axis="0 1 0"/>
            <geom name="bfoot" fromto="0 0 0 0.05 0 -0.2" size="0.046"/>
          </body>
        </body>
      </body>
      <body name="fthigh" pos="0.5 0 0">
        <joint name="fthigh" range="-60 30" axis="0 1 0"/>
        <geom name="fthigh" fromto="0 0 0 -0.1 0 -0.25" size="0.046"/>
        <body name="fshin" pos="-0.1 0 -0.25">
          <joint name="fshin" range="-45 45" axis="0 1 0"/>
          <geom name="fshin" fromto="0 0 0 0.1 0 -0.22" size="0.046"/>
          <body name="ffoot" pos="0.1 0 -0.22">
            <joint name="ffoot" range="-30 30" axis="0 1 0"/>
            <geom name="ffoot" fromto="0 0 0 0 0 -0.2" size="0.046"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="bthigh" joint="bthigh" gear="120"/>
    <motor name="bshin" joint="bshin" gear="90"/>
    <motor name="bfoot" joint="bfoot" gear="60"/>
    <motor name="fthigh" joint="fthigh" gear="120"/>
    <motor name="fshin" joint="fshin" gear="60"/>
    <motor name="ffoot" joint="ffoot" gear="30"/>
  </actuator>
</mujoco>
