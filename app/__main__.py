"""``python -m app`` opens the viewer."""

import sys

from .main import main

if __name__ == "__main__":  # the engine process imports this module again: do nothing then
    sys.exit(main())
