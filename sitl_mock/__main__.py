"""``python -m sitl_mock`` runs a mock vehicle (see ``--help``)."""

import sys

from sitl_mock.cli import main

sys.exit(main())
