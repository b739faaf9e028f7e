"""The measurement cell in MuJoCo: the scene assembled from the Panda and fixture MJCF
(one model for planning and physics), collision and clearance checks with their allowed pairs,
and the live safety shadow that mirrors a real arm into that scene."""
