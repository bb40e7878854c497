"""``python -m f1_marl.cli``: the ``f1-marl`` command."""

import sys

from f1_marl.cli import main

sys.exit(main())
