"""The simulator: what stands in for the world in experiments.

The spaces and their geometry (:mod:`~hintik.sim.spaces`), ray casting
(:mod:`~hintik.sim.world`, :mod:`~hintik.sim.sensor`), the evaluation
(:mod:`~hintik.sim.metrics`), the rollout loop that drives the robot side
(:mod:`~hintik.sim.loop`, :func:`hintik.simulate`), episode results, the paper's
scenarios, and the map-aware reference controller ``distance``
(:mod:`~hintik.sim.distance`), which reads the true walls and so cannot run on a robot.
"""
