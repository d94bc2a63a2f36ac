"""``python -m slave``: the patient-side process (the same as ``telerehab slave``)."""

import sys

from telerehab.cli import main

sys.exit(main(["slave", *sys.argv[1:]]))
