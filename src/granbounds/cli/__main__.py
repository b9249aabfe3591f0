"""``python -m granbounds.cli``: the same as the ``granbounds`` command."""

import sys

from . import main

sys.exit(main())
