#!/usr/bin/env bash
# Install the viewer where needed (Qt's xcb libraries from Debian where apt-get is there, the
# Python packages in .venv) and run it. Arguments go to lbviewer:
#   bash tools/viewer.sh --density 45225
# The install runs only when .venv lacks the viewer or pyproject.toml changed since it ran
# (a stamp file, .venv/.lbviewer-installed); LBVIEWER_REINSTALL=1 forces it.
set -euo pipefail
cd "$(dirname "$0")/.."
stamp=.venv/.lbviewer-installed
needs_install() {
    [ "${LBVIEWER_REINSTALL:-0}" = 1 ] && return 0
    [ -x .venv/bin/lbviewer ] || return 0
    [ -f "$stamp" ] || return 0
    [ pyproject.toml -nt "$stamp" ] && return 0
    .venv/bin/python -c "import app, PySide6, pyvistaqt, superqt" >/dev/null 2>&1 || return 0
    return 1
}
# shellcheck disable=SC2046
bash tools/install-debs.sh $(cat tools/qt-debs.txt)
if needs_install; then
    [ -x .venv/bin/python ] || python3 -m venv .venv
    echo "viewer.sh: installing lbviewer into .venv (once)" >&2
    .venv/bin/python -m pip install -q -e ".[gui]"
    touch "$stamp"
fi
exec .venv/bin/lbviewer "$@"
