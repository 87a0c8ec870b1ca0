<mujoco model="swimmer">
  <option density="1000" viscosity="0.0009" integrator="implicitfast"/>
  <compiler angle="radian" autolimits="true"/>
  <worldbody>
    <body name="head" pos="0 0 0">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="y" type="slide" axis="0 1 0"/>
      <joint name="rz" type="hinge" axis="0 0 1"/>
      <geom type="ellipsoid" size="0.05 0.02 0.02" fluidshape="ellipsoid" contype="0" conaffinity="0"/>
      <body name="tail" pos="-0.05 0 0" axisangle="0 0 1 0.1">
        <joint name="t1" axis="0 0 1" range="-1 1"/>
        <geom type="ellipsoid" pos="-0.04 0 0" size="0.04 0.001 0.02" fluidshape="ellipsoid" fluidcoef="0.5 0.25 1.5 1 1"/>
      </body>
    </body>
  </worldbody>
  <actuator><position joint="t1" kp="0.01" ctrlrange="-1 1"/></actuator>
</mujoco>
