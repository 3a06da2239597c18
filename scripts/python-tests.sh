#!/usr/bin/env bash
# Builds the maces wheel (python/, pyo3 + maturin) into the cached virtual environment of
# scripts/py-venv.sh (made on first use) and runs the Python package's pytest suite. Needs
# the CLI built (cargo build --release) for the test that compares maces.run with `maces
# run`. MACES_PY_VENV names the venv outright.
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
venv=$(scripts/py-venv.sh)
rm -rf "$root/target/wheels-py"
(cd python && "$venv/bin/maturin" build --release --quiet -o "$root/target/wheels-py")
"$venv/bin/pip" install -q --force-reinstall --no-deps "$root"/target/wheels-py/maces-*.whl
cd "$root/target"  # import the installed package, not the source folder
MACES_BIN="$root/target/release/maces" MACES_FIXTURES="${MACES_FIXTURES:-$root/tests/fixtures}" \
    "$venv/bin/python" -m pytest -q "$root/python/tests"
