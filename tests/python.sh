#!/usr/bin/env bash
# The Python package, as a user gets it: the abi3 wheel built with maturin from python/, installed
# with the LeRobot plugin (python/lerobot-plugin) into the Python 3.12 virtualenv of
# tests/compat.sh, then the pytest suite in python/tests:
#   - pitlane/CarRacing-v3 against Gymnasium 1.4.0's own CarRacing-v3 in the same process
#     (tracks, reset observations, action scripts, render frames) and Gymnasium's check_env;
#   - the vector env against SyncVectorEnv over the single env;
#   - lerobot-train on a `pitlane record` dataset with evaluation in Pitlane, then lerobot-eval.
# Runs after `cargo test` (it uses target/debug/pitlane) and tests/compat.sh (which makes the venv).
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-target}"
case "$target" in /*) ;; *) target="$PWD/$target" ;; esac
repo="$PWD"
cache="${PITLANE_CACHE:-$HOME/.cache/pitlane}"
venv="$cache/venv-lerobot-0.6.1"
[ -x "$venv/bin/python" ] || { echo "python: $venv is missing: tests/compat.sh makes it" >&2; exit 1; }

# What the suite needs beside lerobot: Gymnasium's Box2D CarRacing (the reference), pytest, the
# wheel's builder, and accelerate for lerobot-train. Pinned; installed once.
requirements=("Box2D==2.3.10" "pygame-ce==2.5.8" "pytest==9.2.0" "maturin==1.16.0" "accelerate==1.16.0")
if ! "$venv/bin/python" -c "import Box2D, pygame, pytest, accelerate" >/dev/null 2>&1 || [ ! -x "$venv/bin/maturin" ]; then
    echo "python: installing ${requirements[*]} into $venv"
    "$venv/bin/pip" install -q "${requirements[@]}"
fi

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
start=$(date +%s)
# The dev profile (optimised, see Cargo.toml) shares its compiled dependencies with `cargo test`;
# a user's `pip install ./python` builds the release profile.
CARGO_TARGET_DIR="$target" "$venv/bin/maturin" build --quiet -m python/Cargo.toml -o "$work/wheels"
echo "python: wheel built in $(( $(date +%s) - start )) s: $(basename "$work"/wheels/*.whl)"
"$venv/bin/pip" install -q --force-reinstall --no-deps "$work"/wheels/*.whl
"$venv/bin/pip" install -q --force-reinstall --no-deps --no-build-isolation ./python/lerobot-plugin
rm -rf python/lerobot-plugin/build python/lerobot-plugin/*.egg-info

# From outside the source tree, so that the installed package is what gets imported.
cd "$work"
PITLANE_BIN="$target/debug/pitlane" PITLANE_REFERENCE="$repo/../shared/reference/reference-dev.json" \
    "$venv/bin/python" -m pytest -q -p no:cacheprovider "$repo/python/tests"
