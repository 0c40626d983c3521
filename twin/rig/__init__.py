"""The rig's I/O around the arm, as the 80486 sees it (Sec V.A), batched over variants.

``sensors`` (encoders, tachometer A/D, filtered passive velocity), ``actuator`` (the
12-bit D/A and motor command path), ``brake`` (after its latency an equality lock at the
elbow's angle; above its holding rating it slips against its kinetic friction torque and
locks again below the re-lock rate), ``uncertainty`` (the Sec IV disturbance torque),
``disturbances`` (motor response, torque and rate noise, torque pulses), ``faults``
(scheduled faults), ``timing`` (delays and loop overruns), ``frame`` (the per-sample frame
of every channel and the ``Event`` records) and ``io``, which wires them into one component
with one call per stage of a control sample: used alike by the simulation loop and the
dm_control environment.  ``logs`` is the rig log format v1 (what a rig's data acquisition
writes, in counts) and ``compare`` holds a twin's log against a rig's, in counts.  The rig
imports only ``plant`` (and ``fileio``): the layer above, ``twin.sim``, drives it.
"""
