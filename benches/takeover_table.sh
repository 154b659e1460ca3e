#!/usr/bin/env bash
# The recovery table of docs/autopilot.md: models × take-over scenarios over unseen seeds, beside
# the Gymnasium protocol (seeds 0..100) and the paper protocol, as one markdown table.
#
#   benches/takeover_table.sh [SEEDS] MODEL[+RECOVERY]...     e.g. benches/takeover_table.sh 0..100 \
#       assets/models/mynet.safetensors assets/models/mynet-recovery.safetensors \
#       assets/models/mynet.safetensors+assets/models/mynet-recovery.safetensors
#
# MODEL alone drives on after the hand-back too (--recovery-model none); MODEL+RECOVERY is the
# autopilot with RECOVERY after a hand-back (the bundled autopilot is mynet-fast+mynet-recovery).
#
# Every figure comes from `pitlane eval … --json` run here, in this order, with the commands
# printed under the table.
set -euo pipefail
cd "$(dirname "$0")/.."
seeds="${1:-0..100}"
shift || true
[ "$#" -gt 0 ] || set -- assets/models/mynet-fast.safetensors+assets/models/mynet-recovery.safetensors
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/pitlane/target}"
cargo build -q --release
pitlane="$CARGO_TARGET_DIR/release/pitlane"
out="$(mktemp -d)"
trap 'rm -rf "$out"' EXIT
commands=()
for row in "$@"; do
    model="${row%%+*}"
    recovery="none"
    [ "$row" = "$model" ] || recovery="${row#*+}"
    name="$(basename "$model" .safetensors)"
    [ "$recovery" = none ] || name="$name+$(basename "$recovery" .safetensors)"
    for what in takeover gymnasium paper; do
        case "$what" in
            takeover) args=(eval --model "$model" --recovery-model "$recovery" --takeover all --seeds "$seeds" --json) ;;
            gymnasium) args=(eval --model "$model" --recovery-model "$recovery" --json) ;;
            paper) args=(eval --model "$model" --recovery-model "$recovery" --protocol paper --json) ;;
        esac
        commands+=("pitlane ${args[*]}")
        echo "$name: pitlane ${args[*]}" >&2
        "$pitlane" "${args[@]}" > "$out/$name.$what.json"
    done
done
python3 - "$out" "$seeds" "$@" <<'EOF'
import json, os, sys
out, seeds, models = sys.argv[1], sys.argv[2], sys.argv[3:]
def row_name(row):
    return "+".join(os.path.basename(part).removesuffix(".safetensors") for part in row.split("+"))
rows = []
for model in models:
    name = row_name(model)
    load = lambda what: json.load(open(f"{out}/{name}.{what}.json"))
    takeover, gym, paper = load("takeover"), load("gymnasium"), load("paper")
    cells = []
    for s in takeover["scenarios"]:
        t = s["recover_seconds_median"]
        cells.append(f"{100 * s['recovery_rate']:.0f}% ({'%.1f s' % t if t is not None else '–'}, {s['mean']:.0f}, {s['wrong_way']} wrong way)")
    rows.append((name, cells, f"{gym['mean']:.1f} ± {gym['std']:.1f} ({gym['laps_finished']} laps)", f"{paper['mean']:.1f} ± {paper['std']:.1f}"))
scenarios = [s["scenario"] for s in json.load(open(f"{out}/{row_name(models[0])}.takeover.json"))["scenarios"]]
print(f"Recovery rate over seeds {seeds} (median time back on the road, mean score of the {takeover['steps']}-step episode, episodes that turned round); Gymnasium protocol over seeds 0..100; paper protocol.\n")
print("| model | " + " | ".join(scenarios) + " | Gymnasium protocol | paper protocol |")
print("|---|" + "---:|" * (len(scenarios) + 2))
for name, cells, gym, paper in rows:
    print(f"| {name} | " + " | ".join(cells) + f" | {gym} | {paper} |")
EOF
printf '\nCommands:\n'
printf '    %s\n' "${commands[@]}"
