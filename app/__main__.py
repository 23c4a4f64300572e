"""``python -m app`` opens the viewer."""

import sys

from .main import main

sys.exit(main())
