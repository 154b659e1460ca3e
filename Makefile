# The two commands a fresh machine needs: `make run` (the app's main job) and `make test`.
# Both install what is missing first (`make deps`).

REFERENCE ?= ../shared/reference/reference-dev.json
# Debian packages the build needs: gilrs (gamepads) links libudev through pkg-config; the window
# needs libxkbcommon-x11 (keyboard on X11) and a Vulkan driver — mesa's lavapipe renders without a
# GPU, which is how the tests draw the window offscreen.
SYSTEM_PACKAGES ?= pkg-config libudev-dev libxkbcommon-x11-0 mesa-vulkan-drivers

.PHONY: deps run demo parity lint test bench bench-venvs bench-python

deps:
	@command -v cargo >/dev/null || { echo "cargo is missing: install Rust with rustup (https://rustup.rs)"; exit 1; }
	@missing=""; for p in $(SYSTEM_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then echo "installing:$$missing"; apt-get update -qq && apt-get install -y -qq $$missing; fi

# The window: drive, record into recordings/window, watch the balance, autopilot, review.
# Without a display it says so and names the headless commands. The dev profile is optimised
# (see Cargo.toml) and shares its build with `make test`.
run: deps
	cargo run -q -- run

# Headless: three episodes of the scripted expert, as a LeRobot v3.0 dataset and a Rerun file.
demo: deps
	cargo run -q -- record --driver expert --episodes 3 --seed 0 --out recordings/demo --rerun save=recordings/demo.rrd
	cargo run -q -- dataset info recordings/demo

# The simulator's proof of fidelity: every seed and script of a Gymnasium reference file.
parity: deps
	cargo run --release -- parity --reference $(REFERENCE)

# Formatting and lints: rustfmt as rustfmt.toml says, clippy with every warning an error.
lint:
	cargo fmt --all --check
	cargo clippy --workspace --all-targets -q -- -D warnings

# The lints, the Rust tests, the datasets they wrote through lerobot 0.6.1 and Rerun 0.36.3, then
# the Python package (wheel, Gymnasium parity, vector env, LeRobot train/eval).
test: deps lint
	cargo test
	tests/compat.sh
	tests/python.sh

# Pitlane, Gymnasium and envpool side by side (needs the venvs of `make bench-venvs`).
bench-venvs:
	python3 -m venv .venv-gym && .venv-gym/bin/pip install -q -r ../shared/tools/gymnasium/requirements-gymnasium.txt
	python3 -m venv .venv-envpool && .venv-envpool/bin/pip install -q envpool
	python3.12 -m venv $(HOME)/.cache/pitlane/venv-envpool && $(HOME)/.cache/pitlane/venv-envpool/bin/pip install -q envpool==1.2.5 gymnasium==1.4.0 numpy==2.2.6

bench:
	benches/env_side_by_side.sh

# The Python env and vector env beside Gymnasium and envpool (after `make test` and `make bench-venvs`).
bench-python:
	python3 benches/python_side_by_side.py
