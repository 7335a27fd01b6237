"""``python -m siamsa_core.cli``."""

import sys

from siamsa_core.cli import main

sys.exit(main())
