"""Three-dimensional spaces: round pipes (:mod:`hintik.spaces.pipe`) and their geometry
kernels (:mod:`hintik.spaces.pipe_geometry`). The planar spaces stay in :mod:`hintik.space`.
"""
