"""``python -m brachium.cli``: the ``brachium`` command."""

import sys

from brachium.cli import main

sys.exit(main())
