"""``python -m app`` is the ``sparc`` command."""

import sys

from app.cli import main

sys.exit(main())
