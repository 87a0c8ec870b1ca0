<mujoco model="tendons">
  <option timestep="0.005"/>
  <worldbody>
    <light pos="0 0 3"/>
    <site name="floor" type="plane" size="5 5 0.1"/>
    <body name="base" pos="0 0 0.3">
      <joint name="root_x" type="slide" axis="1 0 0"/>
      <joint name="root_z" type="slide" axis="0 0 1"/>
      <geom type="box" size="0.2 0.1 0.05"/>
      <site name="s0" pos="0.2 0 0"/>
      <body name="leg" pos="0.2 0 0">
        <joint name="a" type="hinge" axis="0 1 0" range="-1 1" limited="true"/>
        <geom type="capsule" fromto="0 0 0 0.1 0 -0.2" size="0.03"/>
        <site name="s1" pos="0.1 0 -0.2"/>
        <body name="foot" pos="0.1 0 -0.2">
          <joint type="ball"/><joint type="ball"/><joint name="abc" type="hinge" axis="0 1 0"/>
          <geom type="ellipsoid" size="0.05 0.02 0.01"/>
        </body>
      </body>
    </body>
  </worldbody>
  <tendon>
    <fixed name="coupled"><joint joint="a" coef="1"/><joint joint="b" coef="-0.5"/></fixed>
    <spatial name="cable" width="0.01"><site site="s0"/><site site="s1"/></spatial>
  </tendon>
  <actuator>
    <motor tendon="coupled" gear="20"/>
    <general tendon="cable" gainprm="30" ctrlrange="-1 0" ctrllimited="true"/>
  </actuator>
  <sensor>
    <jointpos joint="a"/>
    <tendonpos tendon="coupled"/>
    <framepos objtype="site" objname="s1"/>
  </sensor>
  <equality><weld body1="a" body2="b"/><connect body1="b" anchor="  "/></equality><equality><joint joint1="a" joint2="b" active="false"/></equality>
  <contact><exclude body1="base" body2="leg"/><exclude body1="base" body2="1,2,3"/></contact>
  <keyframe><key name="k" qpos="0 0.3 0 0"/></keyframe>
</mujoco>
