#!/usr/bin/env bash
# Install everything the tests need (Debian and Python packages) and run the tests.
# Usage: bash tools/test.sh [pytest arguments]   (as root, or with sudo, for Debian packages)
#   bash tools/test.sh                 every test (what CI runs)
#   bash tools/test.sh -m "not slow"   the quick lane (under 3 minutes)
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck disable=SC2046
bash tools/install-debs.sh xvfb xauth $(cat tools/qt-debs.txt)
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[test]"

.venv/bin/ruff check .
.venv/bin/lint-imports
# --durations: the slowest tests, to keep the quick lane quick (mark slow ones `slow`).
xvfb-run -a -s "-screen 0 1920x1200x24" .venv/bin/python -m pytest --durations=15 "$@"
