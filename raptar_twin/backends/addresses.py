"""How a robot or an analyzer is named in a station file, a flag or ``build_bench``: the twin,
or a real device's address. Kept apart from the bench builder so that reading a station (the
``station`` command, a flag's check) imports neither numpy nor MuJoCo."""

from __future__ import annotations

#: The built-in twin (the as-built MuJoCo world, or the virtual PXA).
TWIN = "twin"
#: A real Franka arm: ``franka://HOST``.
FRANKA_SCHEME = "franka://"
