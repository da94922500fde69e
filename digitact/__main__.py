"""``python -m digitact``: the same as the ``digitact`` command."""

import sys

from digitact.cli import main

sys.exit(main())
