import sys

from brooks.cli import main

sys.exit(main())
