"""``python -m master``: the therapist-side program (``telerehab master`` runs the same)."""

import sys

from master.app import main

sys.exit(main())
