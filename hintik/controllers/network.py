"""Old import path of :mod:`hintik.controllers.hint_nn` (kept for one importer).

Only ``hintik/sweeps.py`` (owned by another slice of issue 11) still imports
``hintik.controllers.network``; once it imports ``hintik.controllers.hint_nn`` this
module goes, so that no two modules are called ``network``.
"""

from hintik.controllers.hint_nn import HintNN, HintNNPaper

__all__ = ["HintNN", "HintNNPaper"]
