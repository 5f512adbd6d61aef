"""``python -m clickswarm``: the ``clickswarm`` command."""

import sys

from clickswarm.cli import main

sys.exit(main())
