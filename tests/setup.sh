#!/usr/bin/env bash
# Installs what the test suite needs besides Rust: xmllint (package.xml schema checks) and a
# Python venv at .venv with the third-party peers (rosbags …) from tests/python/requirements.txt.
# Idempotent; run from anywhere.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

if ! command -v xmllint >/dev/null 2>&1; then
    echo "setup: installing libxml2-utils (xmllint)"
    if [ "$(id -u)" = 0 ]; then sudo_cmd=(); else sudo_cmd=(sudo); fi
    "${sudo_cmd[@]}" apt-get update -qq
    DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq libxml2-utils >/dev/null
fi

python="${PYTHON:-python3}"
req=tests/python/requirements.txt
stamp=.venv/.requirements.sha256
want="$(sha256sum "$req" | cut -d' ' -f1)"
if [ ! -x .venv/bin/python ] || [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
    echo "setup: creating .venv from $req"
    "$python" -m venv .venv
    .venv/bin/pip install -q --disable-pip-version-check -r "$req"
    echo "$want" > "$stamp"
fi
echo "setup: ok (xmllint $(xmllint --version 2>&1 | head -1 | awk '{print $NF}'), $(.venv/bin/python --version))"
