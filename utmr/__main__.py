"""``python -m utmr`` is the ``utmr`` command."""

import sys

from utmr.cli import main

sys.exit(main())
