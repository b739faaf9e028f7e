"""What the scan controller drives: the protocols (the seam), clocks, the twin (as-built MuJoCo
world and a physics robot), the real Franka through franky, the PXA driver and virtual PXA, and
``bench``: the one place a campaign's backends are built."""
