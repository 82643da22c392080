"""The simulator's spaces: planar tubes (:mod:`hintik.sim.spaces.tube`), round pipes
(:mod:`hintik.sim.spaces.pipe`), triangle meshes (:mod:`hintik.sim.spaces.mesh`), their geometry
kernels, random generators and start poses.
"""
