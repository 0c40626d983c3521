<!--
  Scene for the passive-jointed arm: includes the robot (passive_arm.xml) and adds the
  integrator settings, floor, light and two cameras.  The timestep below is 1/(2900*4) s: four
  RK4 physics steps per 2.9 kHz control period (Sec V.A sampling rate), the default.  The
  twin's build_model sets timestep = 1 / (sample_rate * substeps) from its PlantConfig, so
  this value is what a plain MuJoCo viewer uses.  See docs/assumptions.md for why RK4 and 4
  substeps.
-->
<mujoco model="passive_arm_scene">
  <include file="passive_arm.xml"/>

  <!-- contact off: every geom is visual (contype 0); nothing in the twin collides, and
       collision detection would cost 20 % of each step for no effect. -->
  <option timestep="8.620689655172414e-05" integrator="RK4" gravity="0 0 -9.81">
    <flag contact="disable"/>
  </option>

  <visual>
    <global offwidth="640" offheight="480"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
             width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="8 8" reflectance="0.1"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="grid" contype="0" conaffinity="0"/>
    <camera name="top" pos="0.2 0 2.2" xyaxes="1 0 0 0 1 0" fovy="45"/>
    <camera name="perspective" pos="1.3 -1.3 1.4" xyaxes="0.707 0.707 0 -0.4 0.4 0.82" fovy="45"/>
  </worldbody>
</mujoco>
