"""``python -m skillbank``: the ``skillbank`` command."""

import sys

from skillbank.cli import main

sys.exit(main())
