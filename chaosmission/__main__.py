"""``python -m chaosmission`` runs the CLI."""

import sys

from chaosmission.cli import main

sys.exit(main())
