"""``python -m brooks``: the ``brooks`` command (brooks/cli.py); the supervisor starts every
service this way."""

import sys

from brooks.cli import main

sys.exit(main())
