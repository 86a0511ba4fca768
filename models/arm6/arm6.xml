<mujoco model="arm6">
  <compiler angle="radian"/>

  <option integrator="implicitfast">
    <flag contact="disable"/>
  </option>

  <worldbody>
    <geom name="floor" size="3 3 0.05" type="plane" contype="0" conaffinity="0" rgba="0.85 0.85 0.85 1"/>
    <geom name="world_to_link1" size="0.100711 0.15" pos="0 0 0.15" quat="0 1 0 0" type="capsule" conaffinity="0" group="1" rgba="0.3 0.45 0.7 1" mass="0"/>
    <light name="sun" pos="0 0 4" type="directional"/>
    <body name="link1" pos="0 0 0.3" quat="0.707107 -0.707107 0 0">
      <inertial pos="0 0 0" mass="200" diaginertia="1 1 1"/>
      <joint name="q1" range="-3.14159 3.14159" pos="0 0.3 0" axis="0 -1 0" limited="true"/>
      <geom name="link1_mass" size="0.130924" conaffinity="0" group="1" rgba="0.9 0.5 0.2 1" mass="0"/>
      <body name="link2">
        <inertial pos="0 0 0" mass="60" diaginertia="0.3 0.3 0.3"/>
        <joint name="q3" type="slide" range="0 0.4" limited="true"/>
        <joint name="q2" range="-0.523599 1.5708" axis="1 0 0" limited="true"/>
        <geom name="link2_mass" size="0.0893488" conaffinity="0" group="1" rgba="0.9 0.5 0.2 1" mass="0"/>
        <geom name="link2_to_link3" size="0.0573861 0.1" pos="0 0 0.1" quat="0 1 0 0" type="capsule" conaffinity="0" group="1" rgba="0.3 0.45 0.7 1" mass="0"/>
        <body name="link3" pos="0 0 0.2">
          <inertial pos="0 0 0" mass="30" diaginertia="0.15 0.15 0.15"/>
          <geom name="link3_mass" size="0.074602" conaffinity="0" group="1" rgba="0.9 0.5 0.2 1" mass="0"/>
          <geom name="link3_to_link4" size="0.0523607 0.15" pos="0 0 0.15" quat="0 1 0 0" type="capsule" conaffinity="0" group="1" rgba="0.3 0.45 0.7 1" mass="0"/>
          <body name="link4" pos="0 0 0.3">
            <inertial pos="0 0 0" mass="20" diaginertia="0.1 0.1 0.1"/>
            <joint name="q4" range="-2 2" axis="1 0 0" limited="true"/>
            <geom name="link4_mass" size="0.0680689" conaffinity="0" group="1" rgba="0.9 0.5 0.2 1" mass="0"/>
            <geom name="link4_to_link5" size="0.0523607 0.15" pos="0 0 0.15" quat="0 1 0 0" type="capsule" conaffinity="0" group="1" rgba="0.3 0.45 0.7 1" mass="0"/>
            <body name="link5" pos="0 0 0.3">
              <inertial pos="0 0 0" mass="20" diaginertia="0.1 0.1 0.1"/>
              <joint name="q5" range="-3.14159 3.14159" pos="0 0 -0.3" limited="true"/>
              <geom name="link5_mass" size="0.0680689" conaffinity="0" group="1" rgba="0.9 0.5 0.2 1" mass="0"/>
              <geom name="link5_to_link6" size="0.0523607 0.1" pos="0 0 0.1" quat="0 1 0 0" type="capsule" conaffinity="0" group="1" rgba="0.3 0.45 0.7 1" mass="0"/>
              <body name="link6" pos="0 0 0.2">
                <inertial pos="0 0 0" mass="20" diaginertia="0.1 0.1 0.1"/>
                <joint name="q6" range="-2 2" axis="1 0 0" limited="true"/>
                <geom name="link6_mass" size="0.0680689" conaffinity="0" group="1" rgba="0.9 0.5 0.2 1" mass="0"/>
                <body name="ee"/>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="q1" joint="q1" ctrlrange="-400 400" ctrllimited="true"/>
    <general name="q2" joint="q2" ctrlrange="-1200 1200" ctrllimited="true"/>
    <general name="q3" joint="q3" ctrlrange="-600 600" ctrllimited="true"/>
    <general name="q4" joint="q4" ctrlrange="-400 400" ctrllimited="true"/>
    <general name="q5" joint="q5" ctrlrange="-5 5" ctrllimited="true"/>
    <general name="q6" joint="q6" ctrlrange="-5 5" ctrllimited="true"/>
  </actuator>
</mujoco>
