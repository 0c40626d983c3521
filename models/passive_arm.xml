<!--
  Generated from the arm description paper.toml (name 'paper', sha256
  5b8dd0dadc2c33496737102be3837809c635ab0cfd575af595e4dd6b5d1ea287) by twin.plant.generate:
      twin arm paper --mjcf models/passive_arm.xml
  Edit the description, not this file (format and naming: docs/arms.md; the choices
  where the paper is silent: twin/plant/generate.py and docs/assumptions.md).
-->
<mujoco model="passive_arm_scene">
  <compiler angle="radian" inertiafromgeom="false"/>

  <option timestep="8.620689655172413e-05" integrator="RK4">
    <flag contact="disable"/>
  </option>

  <default>
    <default class="arm">
      <geom contype="0" conaffinity="0" group="1"/>
      <default class="link">
        <geom size="0.02" type="capsule" rgba="0.55 0.6 0.7 1"/>
      </default>
      <default class="hub">
        <geom size="0.045 0.035" type="cylinder" rgba="0.25 0.25 0.3 1"/>
      </default>
    </default>
  </default>

  <asset>
    <texture type="2d" name="grid" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <worldbody>
    <geom name="floor" size="2 2 0.05" type="plane" contype="0" conaffinity="0" material="grid"/>
    <camera name="top" xyaxes="1 0 0 0 1 0" pos="0.2 0 2.2"/>
    <camera name="perspective" xyaxes="0.707 0.707 0 -0.4 0.4 0.82" pos="1.3 -1.3 1.4"/>
    <light name="sun" pos="0 0 3" type="directional"/>
    <body name="base" childclass="arm" pos="0 0 0.5">
      <geom name="base_hub" class="hub"/>
      <body name="link1">
        <inertial pos="0.1985 0 0" mass="0.874" diaginertia="1e-06 0.1148 0.1148"/>
        <joint name="shoulder" solreflimit="0.0004" solimplimit="0.99 0.99" range="-2.6179938779914944 1.0471975511965976" damping="0.1" frictionloss="0.5"/>
        <geom name="link1_geom" class="link" fromto="0 0 0 0.397 0 0"/>
        <body name="brake_housing" pos="0.397 0 0">
          <inertial pos="0 0 0" mass="2.857"/>
          <geom name="brake_geom" class="hub" rgba="0.75 0.2 0.2 1"/>
        </body>
        <body name="link2" pos="0.397 0 0">
          <inertial pos="0.1525 0 0" mass="0.836" diaginertia="1e-06 0.0065 0.0065"/>
          <joint name="elbow" solreffriction="0.002" solimpfriction="0.9999 0.9999"/>
          <geom name="link2_geom" class="link" fromto="0 0 0.04 0.305 0 0.04"/>
          <body name="payload" pos="0.305 0 0.04">
            <geom name="payload_geom" size="0.03" rgba="0.9 0.7 0.1 1"/>
            <site name="end_effector" size="0.01"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <equality>
    <joint name="brake" joint1="elbow" polycoef="0 0 0 0 0" active="false" solref="0.002" solimp="0.9999 0.9999"/>
  </equality>

  <actuator>
    <general name="motor" joint="shoulder" ctrlrange="-3.5872683 3.5872683" gear="64"/>
  </actuator>
</mujoco>
