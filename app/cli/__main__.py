"""``python -m app.cli``: the ``valve-health`` command."""

import sys

from app.cli import main

sys.exit(main())
