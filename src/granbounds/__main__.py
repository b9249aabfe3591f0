"""``python -m granbounds``: the same as the ``granbounds`` command."""

import sys

from .cli import main

sys.exit(main())
