<!--
  Passive-jointed two-link planar arm (robot only; models/scene.xml adds floor, light, cameras).

  Source of every number: the paper in shared/paper.txt ("Robust Control of Passive-Jointed Robot
  and Experimental Validation Using Sliding Mode").
    Table 1        m1 = 0.874 kg, m2 = 0.836 kg, m3 = 2.857 kg (brake, a point mass at the elbow,
                   on link 1), I1 = 0.1148 kg m^2, I2 = 0.0065 kg m^2 (about each link's centre
                   of mass, vertical axis), l1 = 0.397 m, l1c = 0.1985 m, l2 = 0.305 m,
                   l2c = 0.1525 m.  I1 is taken to INCLUDE the motor rotor's reflected inertia
                   (the paper lists no separate rotor term), so no armature is added here.
    Sec V.A        horizontal plane (both hinge axes vertical: gravity does no work), 64:1 harmonic
                   drive, dc motor rated 508 oz-in = 3.58727 N m at the motor shaft, active sweep
                   "approximately 210 deg".
  Choices where the paper is silent (see docs/assumptions.md):
    * the 210 deg sweep is placed at [-150, +60] deg (asymmetric: the tracking experiment of
      Sec V.C drives the shoulder far negative, see docs/assumptions.md);
    * harmonic-drive friction at the shoulder: viscous 0.1 N m s/rad, Coulomb 0.5 N m
      (defaults below; the twin's ideal configuration zeroes them);
    * the brake is a joint equality on `elbow`, inactive at start; the twin writes the lock
      angle into its data at engagement.  solref/solimp make it stiff (see docs).  While the
      brake slips (above its holding torque) the twin switches the equality off and sets the
      elbow's frictionloss to the kinetic torque; the elbow's solreffriction/solimpfriction
      make that friction as stiff as the lock.  frictionloss is 0 otherwise: no friction
      row, so these settings change nothing while the brake holds or is released.
    * payload: a point mass at the tip of link 2, 0 kg by default (Sec V.D raises it).
    * the shoulder's stops (the ends of the sweep; the paper gives none): a stiff, critically
      damped hard stop, solreflimit = (timeconst 0.0004 s, dampratio 1), solimplimit =
      (0.99, 0.99, 0.001, 0.5, 2).  0.0004 s is 4.6 physics steps of 1/11600 s (MuJoCo
      needs timeconst >= 2 timesteps: with substeps = 1 it silently uses 2 x 1/2900 s).
      MuJoCo scales the stiffness by the effective inertia: about m_eff / timeconst^2 =
      4.0e6 N m/rad with the elbow free (m_eff = 0.633 kg m^2), 5.4e6 with it locked.
      Measured at the fastest hit the motor can make (full torque from the far stop,
      43.5 rad/s, 841 J): 0.32 deg penetration, peak stop torque 1.15e5 N m, 20 % of the
      kinetic energy kept (elbow free; 1.4 % locked), no bad-qacc warning.  MuJoCo's default
      (0.02 s, 0.9/0.95) let the shoulder 16 deg through.  See docs/assumptions.md.
  Units: SI, radians.  diaginertia of a link along x is (1e-6, I, I): MuJoCo needs the triangle
  inequality; only the z (vertical) component enters the planar dynamics.
-->
<mujoco model="passive_arm">
  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>

  <default>
    <default class="arm">
      <geom contype="0" conaffinity="0" group="1"/>
      <joint type="hinge" axis="0 0 1" armature="0" damping="0" frictionloss="0"/>
      <default class="link">
        <geom type="capsule" size="0.02" rgba="0.55 0.6 0.7 1"/>
      </default>
      <default class="hub">
        <geom type="cylinder" size="0.045 0.035" rgba="0.25 0.25 0.3 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" pos="0 0 0.5" childclass="arm">
      <geom name="base_hub" class="hub"/>
      <body name="link1">
        <joint name="shoulder" range="-2.6179938779914944 1.0471975511965976"
               damping="0.1" frictionloss="0.5"
               solreflimit="0.0004 1" solimplimit="0.99 0.99 0.001 0.5 2"/>
        <inertial pos="0.1985 0 0" mass="0.874" diaginertia="1e-6 0.1148 0.1148"/>
        <geom name="link1_geom" class="link" fromto="0 0 0 0.397 0 0"/>
        <body name="brake_housing" pos="0.397 0 0">
          <inertial pos="0 0 0" mass="2.857" diaginertia="0 0 0"/>
          <geom name="brake_geom" class="hub" rgba="0.75 0.2 0.2 1"/>
        </body>
        <body name="link2" pos="0.397 0 0">
          <joint name="elbow" solreffriction="0.002 1"
                 solimpfriction="0.9999 0.9999 0.001 0.5 2"/>
          <inertial pos="0.1525 0 0" mass="0.836" diaginertia="1e-6 0.0065 0.0065"/>
          <geom name="link2_geom" class="link" fromto="0 0 0.04 0.305 0 0.04"/>
          <body name="payload" pos="0.305 0 0.04">
            <geom name="payload_geom" type="sphere" size="0.03" rgba="0.9 0.7 0.1 1"/>
            <site name="end_effector" size="0.01"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <!-- ctrl is the motor-shaft torque in N m; gear 64 gives the joint torque. -->
    <motor name="motor" joint="shoulder" gear="64" ctrlrange="-3.5872683 3.5872683"/>
  </actuator>

  <equality>
    <joint name="brake" joint1="elbow" polycoef="0 0 0 0 0" active="false"
           solref="0.002 1" solimp="0.9999 0.9999 0.001 0.5 2"/>
  </equality>
</mujoco>
