#!/usr/bin/env bash
# Install the viewer (Qt's xcb libraries from Debian where apt-get is there, the Python
# packages in .venv) and run it. Arguments go to lbviewer: `bash tools/viewer.sh --density 45225`.
set -euo pipefail
cd "$(dirname "$0")/.."
# shellcheck disable=SC2046
bash tools/install-debs.sh $(cat tools/qt-debs.txt)
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install -q -e ".[gui]"
exec .venv/bin/lbviewer "$@"
