"""``python -m slave``: the patient-side program (``telerehab slave`` runs the same)."""

import sys

from slave.app import main

sys.exit(main())
