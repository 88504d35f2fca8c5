"""``python -m robobs``: the ``robobs`` command."""

import sys

from .cli import main

sys.exit(main())
