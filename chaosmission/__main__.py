"""``python -m chaosmission`` runs the CLI."""

import sys

from chaosmission.cli.main import main

sys.exit(main())
