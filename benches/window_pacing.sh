#!/usr/bin/env bash
# The real window under Xvfb (a software renderer: lavapipe), recording for SECONDS of wall-clock
# time: frames saved against 50 per second. xdotool presses the keys: Space starts the scripted
# expert (the window waits for the first input), Ctrl+Q closes the window, which saves the
# recording. Also takes a screenshot of the window mid-run.
#   benches/window_pacing.sh [SECONDS] [WIDTHxHEIGHT] [MODE]      (default 60 1600x950 expert)
# Needs Xvfb and xdotool (Debian: apt install xvfb xdotool x11-apps imagemagick).
set -euo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-60}"; size="${2:-1600x950}"; mode="${3:-expert}"
bin="${PITLANE:-${CARGO_TARGET_DIR:-target}/release/pitlane}"
[ -x "$bin" ] || { echo "$bin is missing: cargo build --release (or set PITLANE)" >&2; exit 1; }
work="$(mktemp -d)"
display=":$((90 + RANDOM % 100))"
Xvfb "$display" -screen 0 1920x1080x24 >/dev/null 2>&1 &
xvfb=$!
trap 'kill $xvfb 2>/dev/null; rm -rf "$work"' EXIT
export DISPLAY="$display" XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-$work}"
sleep 1
"$bin" run --mode "$mode" --seed 1 --record --recordings "$work" --dataset pacing >"$work/app.log" 2>&1 &
app=$!
win=""
for _ in $(seq 120); do win="$(xdotool search --name '^Pitlane$' 2>/dev/null | head -1 || true)"; [ -n "$win" ] && break; sleep 0.5; done
[ -n "$win" ] || { echo "the window did not open:"; cat "$work/app.log"; exit 1; }
xdotool windowsize "$win" "${size%x*}" "${size#*x}"
xdotool windowactivate "$win" 2>/dev/null || xdotool windowfocus "$win"
sleep 3
started=$(date +%s.%N)
xdotool key --window "$win" space
sleep "$(python3 -c "print($seconds / 2)")"
import -window root "$work/shot.png" 2>/dev/null && cp "$work/shot.png" "${SHOT:-/tmp/window_pacing.png}" || true
sleep "$(python3 -c "print($seconds / 2)")"
xdotool key --window "$win" ctrl+q
stopped=$(date +%s.%N)
wait "$app" || true
frames=$("$bin" dataset info "$work/pacing" --json | python3 -c 'import json,sys; print(json.load(sys.stdin)["frames"])')
python3 - "$started" "$stopped" "$frames" "$size" "$mode" <<'PY'
import sys
started, stopped, frames = float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])
wall = stopped - started
due = 50 * wall
print(f"{sys.argv[4]} {sys.argv[5]}: {frames} frames recorded in {wall:.2f} s of wall-clock time; "
      f"{due:.0f} due at 50 Hz: {100 * frames / due:.1f}% of real time ({frames - due:+.0f} frames)")
PY
grep -i -E "stalled|error" "$work/app.log" | head -5 || true
