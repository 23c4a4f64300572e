#!/usr/bin/env bash
# Install the viewer (Qt's xcb libraries from Debian where apt is there, Python packages in
# .venv) and run it. Arguments go to lbviewer, e.g. `bash tools/viewer.sh --density 45225`.
set -euo pipefail
cd "$(dirname "$0")/.."
debs=(libgl1 libegl1 libxkbcommon-x11-0 libxcb-cursor0 libxcb-icccm4 libxcb-keysyms1
      libxcb-image0 libxcb-render-util0 libxcb-xinerama0 libxcb-xkb1 libxcb-shape0
      libxcb-randr0 libdbus-1-3 libfontconfig1)
if command -v apt-get >/dev/null 2>&1; then
    missing=()
    for p in "${debs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
    if [ ${#missing[@]} -gt 0 ]; then
        SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"
        $SUDO apt-get update -qq
        DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends \
            "${missing[@]}" >/dev/null
    fi
fi
[ -x .venv/bin/python ] || python3 -m venv .venv
.venv/bin/python -m pip install -q -e ".[gui]"
exec .venv/bin/lbviewer "$@"
