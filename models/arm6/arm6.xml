<mujoco model="arm6">
  <compiler angle="radian" />
  <option integrator="implicitfast">
    <flag contact="disable" />
  </option>
  <asset>
    <texture type="skybox" colorspace="auto" name="sky" builtin="gradient" rgb1="0.55 0.7 0.9" rgb2="0.95 0.97 1" width="64" height="384" />
    <texture type="2d" colorspace="auto" name="grid" builtin="checker" rgb1="0.82 0.82 0.8" rgb2="0.7 0.7 0.68" width="64" height="64" />
    <material name="floor" texture="grid" texrepeat="3 3" />
  </asset>
  <worldbody>
    <geom name="floor" size="3.0 3.0 0.05" type="plane" contype="0" conaffinity="0" material="floor" />
    <geom name="world_to_link1" size="0.10071067811865475 0.15" pos="0.0 0.0 0.15" quat="6.123233995736766e-17 1.0 0.0 0.0" type="capsule" conaffinity="0" group="1" rgba="0.3 0.45 0.7 1" mass="0" />
    <light name="sun" pos="0 0 4" type="directional" />
    <body name="link1" pos="0.0 0.0 0.3" quat="0.7071067811865476 -0.7071067811865475 0.0 0.0">
      <inertial pos="0.0 0.0 0.0" mass="200.0" diaginertia="1.0 1.0 1.0" />
      <joint name="q1" range="-3.141592653589793 3.141592653589793" pos="0.0 0.3 -1.8369701987210297e-17" axis="0.0 -1.0 6.123233995736766e-17" limited="true" />
      <geom name="link1_mass" size="0.1309238815542512" conaffinity="0" group="1" rgba="0.9 0.5 0.2 1" mass="0" />
      <body name="link2">
        <inertial pos="0.0 0.0 0.0" mass="60.0" diaginertia="0.3 0.3 0.3" />
        <joint name="q3" type="slide" range="0.0 0.4" limited="true" />
        <joint name="q2" range="-0.5235987755982988 1.5707963267948966" axis="1.0 0.0 0.0" limited="true" />
        <geom name="link2_mass" size="0.08934878350069643" conaffinity="0" group="1" rgba="0.9 0.5 0.2 1" mass="0" />
        <geom name="link2_to_link3" size="0.057386127875258305 0.1" pos="0.0 0.0 0.1" quat="6.123233995736766e-17 1.0 0.0 0.0" type="capsule" conaffinity="0" group="1" rgba="0.3 0.45 0.7 1" mass="0" />
        <body name="link3" pos="0.0 0.0 0.2">
          <inertial pos="0.0 0.0 0.0" mass="30.0" diaginertia="0.15 0.15 0.15" />
          <geom name="link3_mass" size="0.0746019662378358" conaffinity="0" group="1" rgba="0.9 0.5 0.2 1" mass="0" />
          <geom name="link3_to_link4" size="0.0523606797749979 0.15" pos="0.0 0.0 0.15" quat="6.123233995736766e-17 1.0 0.0 0.0" type="capsule" conaffinity="0" group="1" rgba="0.3 0.45 0.7 1" mass="0" />
          <body name="link4" pos="0.0 0.0 0.3">
            <inertial pos="0.0 0.0 0.0" mass="20.0" diaginertia="0.1 0.1 0.1" />
            <joint name="q4" range="-2.0 2.0" axis="1.0 0.0 0.0" limited="true" />
            <geom name="link4_mass" size="0.06806888370749727" conaffinity="0" group="1" rgba="0.9 0.5 0.2 1" mass="0" />
            <geom name="link4_to_link5" size="0.0523606797749979 0.15" pos="0.0 0.0 0.15" quat="6.123233995736766e-17 1.0 0.0 0.0" type="capsule" conaffinity="0" group="1" rgba="0.3 0.45 0.7 1" mass="0" />
            <body name="link5" pos="0.0 0.0 0.3">
              <inertial pos="0.0 0.0 0.0" mass="20.0" diaginertia="0.1 0.1 0.1" />
              <joint name="q5" range="-3.141592653589793 3.141592653589793" pos="0.0 0.0 -0.3" limited="true" />
              <geom name="link5_mass" size="0.06806888370749727" conaffinity="0" group="1" rgba="0.9 0.5 0.2 1" mass="0" />
              <geom name="link5_to_link6" size="0.0523606797749979 0.1" pos="0.0 0.0 0.1" quat="6.123233995736766e-17 1.0 0.0 0.0" type="capsule" conaffinity="0" group="1" rgba="0.3 0.45 0.7 1" mass="0" />
              <body name="link6" pos="0.0 0.0 0.2">
                <inertial pos="0.0 0.0 0.0" mass="20.0" diaginertia="0.1 0.1 0.1" />
                <joint name="q6" range="-2.0 2.0" axis="1.0 0.0 0.0" limited="true" />
                <geom name="link6_mass" size="0.06806888370749727" conaffinity="0" group="1" rgba="0.9 0.5 0.2 1" mass="0" />
                <body name="ee" />
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <general name="q1" joint="q1" ctrlrange="-400.0 400.0" ctrllimited="true" />
    <general name="q2" joint="q2" ctrlrange="-1200.0 1200.0" ctrllimited="true" />
    <general name="q3" joint="q3" ctrlrange="-600.0 600.0" ctrllimited="true" />
    <general name="q4" joint="q4" ctrlrange="-400.0 400.0" ctrllimited="true" />
    <general name="q5" joint="q5" ctrlrange="-5.0 5.0" ctrllimited="true" />
    <general name="q6" joint="q6" ctrlrange="-5.0 5.0" ctrllimited="true" />
  </actuator>
</mujoco>
