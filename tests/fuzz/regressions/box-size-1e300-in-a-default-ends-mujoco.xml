<mujoco model="defaults">
  <compiler angle="degree" inertiafromgeom="true"/>
  <default>
    <joint damping="0.1" limited="true" range="-45 45"/>
    <geom type="capsule" size="0.04" density="500"/>
    <default class="leg">
      <geom type="box" size="1e300 1e300 1e300"/>
      <default class="foot"><geom type="sphere" size="0.05"/></default>
    </default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="5 5 0.1"/>
    <body name="torso" pos="0 0 0.5" childclass="leg">
      <freejoint/>
      <geom name="t" fromto="-0.2 0 0 0.2 0 0"/>
      <body name="thigh" pos="0.2 0 0">
        <joint name="hip" axis="0 1 0"/>
        <geom fromto="0 0 0 0 0 -0.2"/>
        <body name="shin" pos="0 0 -0.2">
          <joint name="knee" axis="0 1 0" range="-90 0"/>
          <geom class="foot" pos="0 0 -0.1"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="hip" gear="50" ctrlrange="-1 1" ctrllimited="true"/>
    <position joint="knee" kp="10" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
