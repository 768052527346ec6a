"""``python -m ftcontrol``: the command line (:mod:`ftcontrol.cli`)."""

import sys

from ftcontrol.cli import main

sys.exit(main())
