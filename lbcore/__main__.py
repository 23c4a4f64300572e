"""``python -m lbcore`` runs the command line."""

import sys

from .cli import main

if __name__ == "__main__":  # figure --jobs workers import this module again
    sys.exit(main())
