#!/usr/bin/env bash
# Compatibility of the datasets Pitlane writes with the real consumers:
#   - lerobot 0.6.1 (`../shared/tools/lerobot/loadcheck.py`, Python 3.12) loads the dataset the
#     kill test recovered, datasets recovered after saves interrupted by the fault-injection
#     test, and a fresh 3-episode expert recording;
#   - `pitlane dataset check` agrees with lerobot on every dataset of the corpus test (good and
#     damaged ones, `tests/lerobot_verdict.py`): any disagreement fails;
#   - stats.json equals lerobot's own `aggregate_stats` of the per-episode statistics;
#   - `pitlane dataset delete` gives what lerobot-edit-dataset's delete_episodes gives from the
#     same dataset (`tests/lerobot_delete_compare.py`), and the result loads in lerobot;
#   - Rerun 0.36.3 (`rerun DIR`) imports the recording with one image chunk per episode, and
#     `rerun rrd verify` accepts the .rrd the telemetry test wrote.
# Runs after `cargo test` (it reads the kill test's dataset from target/tmp). The venvs live
# in ~/.cache/pitlane so later runs on the same machine reuse them.
set -euo pipefail
cd "$(dirname "$0")/.."
target="${CARGO_TARGET_DIR:-target}"
cache="${PITLANE_CACHE:-$HOME/.cache/pitlane}"
mkdir -p "$cache"

python312=""
for candidate in python3.12 "$HOME"/.pyenv/versions/3.12*/bin/python3.12 /usr/local/bin/python3.12; do
    # pyenv's shims exist for versions that are not selected: ask each one for its version.
    if "$candidate" -c 'import sys; assert sys.version_info[:2] == (3, 12)' >/dev/null 2>&1; then python312="$candidate"; break; fi
done
if [ -z "$python312" ]; then
    echo "compat: Python 3.12 is needed for lerobot 0.6.1 (pip on 3.11 only offers lerobot <= 0.4.4); install it (e.g. pyenv install 3.12) and rerun" >&2
    exit 1
fi

venv_lerobot="$cache/venv-lerobot-0.6.1"
if ! "$venv_lerobot/bin/python" -c "import lerobot.datasets.lerobot_dataset" >/dev/null 2>&1; then
    echo "compat: creating $venv_lerobot (lerobot[dataset]==0.6.1; first time only, a few GB)"
    rm -rf "$venv_lerobot"
    "$python312" -m venv "$venv_lerobot"
    "$venv_lerobot/bin/pip" install -q "lerobot[dataset]==0.6.1"
fi
venv_rerun="$cache/venv-rerun-0.36.3"
if ! "$venv_rerun/bin/rerun" --version 2>/dev/null | grep -q "0.36.3"; then
    echo "compat: creating $venv_rerun (rerun-sdk==0.36.3)"
    rm -rf "$venv_rerun"
    python3 -m venv "$venv_rerun"
    "$venv_rerun/bin/pip" install -q "rerun-sdk==0.36.3"
fi

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
pitlane="$target/debug/pitlane"
[ -x "$pitlane" ] || { echo "compat: $pitlane is missing: run cargo test first" >&2; exit 1; }

killed="$target/tmp/it-killed/ds"
[ -f "$killed/meta/info.json" ] || { echo "compat: $killed is missing: the kill test did not run" >&2; exit 1; }
"$pitlane" record --driver expert --episodes 3 --seed 0 --out "$work/demo" >/dev/null

passed=0; failed=0
check() {
    local name="$1"; shift
    if "$@" > "$work/$name.log" 2>&1; then
        passed=$((passed + 1)); echo "compat: $name ok"
    else
        failed=$((failed + 1)); echo "compat: $name FAILED"; tail -20 "$work/$name.log"
    fi
}
loadcheck() { HF_DATASETS_CACHE="$work/hf-$1" "$venv_lerobot/bin/python" ../shared/tools/lerobot/loadcheck.py "$2" --deltas | tee /dev/stderr | grep -q LOAD_OK; }
rerun_import() {
    # rerun exits 0 even when an import fails: count the image chunks instead.
    RERUN_ANALYTICS=0 "$venv_rerun/bin/rerun" "$work/demo" --bind 127.0.0.1 --save "$work/demo.rrd"
    ! grep -q -E "Failed to (import|load)" "$work/rerun_import.log"
    local chunks; chunks=$("$venv_rerun/bin/rerun" rrd print "$work/demo.rrd" | grep -c '/observation.image')
    echo "image chunks: $chunks"; [ "$chunks" -eq 3 ]
}
# The corpus: lerobot's verdict and Pitlane's check on each case, side by side.
corpus_agrees() {
    local cases="$target/tmp/it-corpus/cases.json"
    [ -f "$cases" ] || { echo "$cases is missing: the corpus test did not run"; return 1; }
    local roots; roots=$(python3 -c 'import json,sys; print("\n".join(c["root"] for c in json.load(open(sys.argv[1]))))' "$cases")
    # shellcheck disable=SC2086
    "$venv_lerobot/bin/python" tests/lerobot_verdict.py $roots > "$work/verdicts.jsonl"
    # Each verdict beside `pitlane dataset check`'s: at least 20 cases, no disagreement.
    python3 - "$pitlane" "$work/verdicts.jsonl" <<'PY'
import json, subprocess, sys
pitlane, verdicts = sys.argv[1], [json.loads(line) for line in open(sys.argv[2])]
disagree = 0
for v in verdicts:
    report = json.loads(subprocess.run([pitlane, "dataset", "check", v["root"], "--json"], capture_output=True, text=True).stdout)
    mine = not report["errors"]
    name = v["root"].rstrip("/").split("/")[-1]
    if mine == v["ok"]:
        print(f"  agree  ({v['ok']}) {name} {v['why'] or ''}")
    else:
        disagree += 1
        print(f"  DISAGREE: lerobot {v['ok']}, pitlane check {mine}: {name} {v['why'] or ''} {report['errors']}")
sys.exit(0 if len(verdicts) >= 20 and disagree == 0 else 1)
PY
}
# The append killed at its last operation (after the commit), recovered by the next writer.
faulted=$(ls -d "$target"/tmp/it-fault-append-Kill-*/ds 2>/dev/null | sort -V | tail -1)
[ -n "$faulted" ] || { echo "compat: no dataset of the fault-injection test: it did not run" >&2; exit 1; }
rrd="$target/tmp/it-rerun-record/demo.rrd"
[ -f "$rrd" ] || { echo "compat: $rrd is missing: the Rerun test did not run" >&2; exit 1; }
check rerun_verifies_recorded_rrd "$venv_rerun/bin/rerun" rrd verify "$rrd"
check lerobot_loads_killed_and_recovered loadcheck killed "$killed"
check lerobot_loads_expert_demo loadcheck demo "$work/demo"
check lerobot_loads_a_save_recovered_after_a_kill loadcheck faulted "$faulted"
check stats_json_is_lerobots_aggregate "$venv_lerobot/bin/python" tests/lerobot_stats.py "$work/demo"
check check_agrees_with_lerobot_on_the_corpus corpus_agrees
check rerun_imports_expert_demo rerun_import
delete_like_lerobot() {
    cp -r "$work/demo" "$work/deleted-by-pitlane"
    "$pitlane" dataset delete "$work/deleted-by-pitlane" --episode 1
    (cd "$work" && HF_HUB_OFFLINE=1 "$venv_lerobot/bin/lerobot-edit-dataset" --repo_id local/demo --root "$work/demo" \
        --new_root "$work/deleted-by-lerobot" --operation.type delete_episodes --operation.episode_indices "[1]")
    HF_HUB_OFFLINE=1 "$venv_lerobot/bin/python" tests/lerobot_delete_compare.py "$work/deleted-by-pitlane" "$work/deleted-by-lerobot" | grep DELETE_SAME
    loadcheck deleted "$work/deleted-by-pitlane"
}
check delete_matches_lerobot_edit_dataset delete_like_lerobot
echo "compat: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
