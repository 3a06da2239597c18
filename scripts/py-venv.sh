#!/usr/bin/env bash
# Prints the path of a Python venv with scripts/requirements-ci.txt installed, making it
# first if needed. MACES_PY_VENV names it outright; otherwise it lives under
# ${XDG_CACHE_HOME:-~/.cache}/maces/ keyed by a hash of the requirements and the Python
# version, so a machine that ran CI before reuses it (torch is a large download) and a
# changed requirements file gets a fresh one. pip's own cache is kept beside it.
set -euo pipefail
cd "$(dirname "$0")/.."
req=scripts/requirements-ci.txt
if [[ -n "${MACES_PY_VENV:-}" ]]; then
    venv=$MACES_PY_VENV
else
    key=$( (cat "$req"; python3 --version) | sha256sum | cut -c1-16)
    venv="${XDG_CACHE_HOME:-$HOME/.cache}/maces/py-venv-$key"
fi
if [[ ! -f "$venv/.maces-complete" ]]; then
    cache="${XDG_CACHE_HOME:-$HOME/.cache}/maces/pip"
    mkdir -p "$cache" "$(dirname "$venv")"
    # The marker comes last: an interrupted install is never taken for a complete one.
    rm -rf "$venv"
    echo "maces: making the Python venv $venv (once per requirements file)" >&2
    python3 -m venv "$venv" >&2
    "$venv/bin/pip" install -q --cache-dir "$cache" --upgrade pip >&2
    # Retries: torch's wheels are large, and a dropped connection should not fail CI.
    "$venv/bin/pip" install -q --cache-dir "$cache" --retries 10 --resume-retries 10 -r "$req" >&2
    touch "$venv/.maces-complete"
fi
echo "$venv"
