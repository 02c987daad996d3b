"""``python -m linkacq`` runs the command line."""

import sys

from linkacq.cli import main

sys.exit(main())
