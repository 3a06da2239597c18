#!/usr/bin/env bash
# Builds the maces wheel (python/, pyo3 + maturin) into a fresh virtual environment and runs
# the Python package's pytest suite. Needs the CLI built (cargo build --release) for the test
# that compares maces.run with `maces run`. MACES_PY_VENV names the venv (default target/py-venv).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$PWD
venv=${MACES_PY_VENV:-$root/target/py-venv}
python3 -m venv "$venv"
"$venv/bin/pip" install -q --upgrade pip
# stable-baselines3 brings torch (a large download) for the SB3-on-maces test; tensorboard
# reads maces's event files back (tests/experiment_runs.rs, run by .ci/run with --ignored).
# Retries: torch's wheels are large, and a dropped connection should not fail CI.
"$venv/bin/pip" install -q --retries 10 --resume-retries 10 maturin numpy gymnasium pytest pandas stable-baselines3 safetensors tensorboard
rm -rf "$root/target/wheels-py"
(cd python && "$venv/bin/maturin" build --release --quiet -o "$root/target/wheels-py")
"$venv/bin/pip" install -q --force-reinstall --no-deps "$root"/target/wheels-py/maces-*.whl
cd "$root/target"  # import the installed package, not the source folder
MACES_BIN="$root/target/release/maces" MACES_FIXTURES="${MACES_FIXTURES:-$root/tests/fixtures}" \
    "$venv/bin/python" -m pytest -q "$root/python/tests"
