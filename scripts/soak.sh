#!/usr/bin/env bash
# A long run of the whole pipeline on the embedded default (not part of the tests): starts
# `teleop run`, calibrates it with the wizard (the scripted operator follows the prompts), lets
# the operator perform the task in a loop, and reports rates, restarts, latency, command counts
# and every process's resident memory at the start and the end.
#
# Usage: scripts/soak.sh [SECONDS]   (default 600); the report goes to stdout, the status lines
# to $RGBD_TELEOP_HOME/runs/soak-<time>/status.jsonl.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
seconds=${1:-600}
home=${RGBD_TELEOP_HOME:-$HOME/.cache/rgbd-teleop}
out=$home/runs/soak-$(date +%s)
mkdir -p "$out"
bin=target/release
[[ -x $bin/teleop ]] || { echo "build first: cargo build --release --workspace" >&2; exit 1; }
export RGBD_TELEOP_DOMAIN=soak_$$
rss() { # pid -> RSS MiB
  awk '/VmRSS/ { printf "%.1f", $2 / 1024 }' "/proc/$1/status" 2>/dev/null || echo "-"
}
pids() { # the supervisor's children, by program
  for p in $(pgrep -P "$sup"); do echo "$(tr -d '\0' < /proc/$p/comm) $p"; done
}
"$bin/teleop" run --seconds "$seconds" --status-jsonl "$out/status.jsonl" 2> "$out/teleop.log" &
sup=$!
sleep 8
"$bin/teleop" calibrate --yes --countdown 1 > "$out/calibrate.log"
sleep 5
echo "start (t = $(date +%T)):" | tee "$out/rss-start.txt"
{ echo "teleop $sup $(rss "$sup")"; pids | while read -r name pid; do echo "$name $pid $(rss "$pid")"; done; } | tee -a "$out/rss-start.txt"
sleep $((seconds - 30))
echo "end (t = $(date +%T)):" | tee "$out/rss-end.txt"
{ echo "teleop $sup $(rss "$sup")"; pids | while read -r name pid; do echo "$name $pid $(rss "$pid")"; done; } | tee -a "$out/rss-end.txt"
wait "$sup"
python3 - "$out/status.jsonl" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
rows = [r for r in rows if r["t_s"] > 20]  # after calibration
def mean(f):
    v = [f(r) for r in rows if f(r) is not None]
    return sum(v) / len(v) if v else float("nan")
print(f"status periods: {len(rows)} over {rows[-1]['t_s'] - rows[0]['t_s']:.0f} s")
for s in ["camera", "pose", "correspondence", "arm"]:
    rates = [r["stages"][s]["rate_hz"] for r in rows]
    print(f"{s:<15} rate mean {sum(rates)/len(rates):6.1f} Hz  min {min(rates):6.1f}  restarts {rows[-1]['stages'][s]['restarts']}")
print(f"arm applied {mean(lambda r: r['arm_applied_hz']):.1f}/s held {mean(lambda r: r['arm_held_hz']):.1f}/s rejected {mean(lambda r: r['arm_rejected_hz']):.2f}/s")
p50 = [r["end_to_end_ms"]["p50"] for r in rows if r.get("end_to_end_ms")]
p99 = [r["end_to_end_ms"]["p99"] for r in rows if r.get("end_to_end_ms")]
print(f"end to end p50 {sorted(p50)[len(p50)//2]:.1f} ms (median of periods), worst period p99 {max(p99):.1f} ms")
PY
echo "files: $out"
