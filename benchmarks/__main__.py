"""``python -m benchmarks`` runs the command-line interface."""

import sys

from benchmarks.cli import main

sys.exit(main())
