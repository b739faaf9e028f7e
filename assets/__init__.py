"""Project-authored MJCF models, installed as ``raptar_twin.assets``: ``panda/`` (the arm's
kinematics, limits, inertias and collision primitives) and ``fixtures/`` (bracket, horn, mixer,
table, riser, DUT, absorbers, corner reflector). Read them through
``importlib.resources.files("raptar_twin.assets")``."""
