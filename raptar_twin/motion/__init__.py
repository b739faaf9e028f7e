"""From probe pose to timed joint trajectory: IK candidates (analytic enumeration plus mink)
and their filters, OMPL joint-space planning with a safe edge check and fallback via home, time
parameterization at the scenario's scaling, the per-point motion planner and the planner bench."""
