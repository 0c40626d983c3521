"""The twin held against a rig: replay rig logs open loop, calibrate plant parameters."""
