"""``python -m safewalk.cli``."""

import sys

from safewalk.cli.main import main

sys.exit(main())
