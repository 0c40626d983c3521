"""The rig's I/O around the arm, as the 80486 sees it (Sec V.A), batched over variants.

``sensors`` (encoders, tachometer A/D, filtered passive velocity), ``actuator`` (the
12-bit D/A and motor command path), ``brake`` (the joint equality with latency),
``uncertainty`` (the Sec IV disturbance torque), ``faults`` (scheduled faults), ``timing``
(delays and loop overruns) and ``io``, which wires them into one component with one call
per stage of a control sample: used alike by the simulation loop and the dm_control
environment.
"""
