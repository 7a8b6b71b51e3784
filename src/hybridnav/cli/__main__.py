"""``python -m hybridnav.cli``."""

import sys

from hybridnav.cli.main import main

sys.exit(main())
