"""Software in the loop: the twin as the rig for a controller in another process (issue 20)."""
