"""``python -m hybridnav.cli``."""

import sys

from hybridnav.cli.parser import main

sys.exit(main())
