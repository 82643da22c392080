"""``python -m hintik.cli``: the ``hintik`` command line."""

import sys

from hintik.cli import main

sys.exit(main())
