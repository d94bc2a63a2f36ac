"""``python -m master``: the therapist-side process (the same as ``telerehab master``)."""

import sys

from telerehab.cli import main

sys.exit(main(["master", *sys.argv[1:]]))
