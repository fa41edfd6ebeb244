#!/usr/bin/env bash
# A long recording (not part of the tests): `teleop run --record` on the embedded default for an
# hour, calibrated by the wizard (the scripted operator follows the prompts), with an episode
# every few minutes (`teleop episode start/stop`, every fourth one discarded). Reports, at the
# start and at the end: the disk rate, the teleop process's CPU and that of its encoder threads,
# its resident memory; and at the end the operator camera's frames written against those it
# captured, and the encoders' drops.
#
# Usage: scripts/long-run-recording.sh [SECONDS] [EPISODE_EVERY_S]   (default 3600, 180)
# Output: $RGBD_TELEOP_HOME/runs/long-run-<time>/ (the recording, status.jsonl, report.txt).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
seconds=${1:-3600}
every=${2:-180}
home=${RGBD_TELEOP_HOME:-$HOME/.cache/rgbd-teleop}
out=$home/runs/long-run-$(date +%s)
mkdir -p "$out"
bin=${CARGO_TARGET_DIR:-target}/release
[[ -x $bin/teleop ]] || { echo "build first: cargo build --release --workspace" >&2; exit 1; }
export RGBD_TELEOP_DOMAIN=longrun_$$
rec=$out/long.mcap
"$bin/teleop" run --seconds "$seconds" --record "$rec" --console off \
  --status-jsonl "$out/status.jsonl" 2> "$out/teleop.log" &
sup=$!
sleep 8
"$bin/teleop" calibrate --yes --countdown 1 > "$out/calibrate.log"

cpu_ticks() { # pid [tid] -> utime + stime in clock ticks
  local f=/proc/$1/stat; [[ -n ${2:-} ]] && f=/proc/$1/task/$2/stat
  awk '{ print $14 + $15 }' "$f" 2>/dev/null || echo 0
}
encoder_ticks() { # the encoder threads' ticks, summed
  local sum=0
  for t in /proc/$sup/task/*; do
    if grep -q '^encode' "$t/comm" 2>/dev/null; then sum=$((sum + $(cpu_ticks "$sup" "${t##*/}"))); fi
  done
  echo $sum
}
sample() { # label: 30 s of disk rate, CPU (process, encoders) and RSS
  local hz size0 size1 p0 p1 e0 e1
  hz=$(getconf CLK_TCK)
  size0=$(stat -c %s "$rec"); p0=$(cpu_ticks "$sup"); e0=$(encoder_ticks)
  sleep 30
  size1=$(stat -c %s "$rec"); p1=$(cpu_ticks "$sup"); e1=$(encoder_ticks)
  awk -v l="$1" -v s0="$size0" -v s1="$size1" -v p0="$p0" -v p1="$p1" -v e0="$e0" -v e1="$e1" -v hz="$hz" \
      -v rss="$(awk '/VmRSS/ { print $2 / 1024 }' /proc/$sup/status)" 'BEGIN {
    printf "%s: disk %.2f MB/s, teleop %.0f%% of a core (encoders %.0f%%), RSS %.0f MiB\n",
      l, (s1 - s0) / 30 / 1e6, (p1 - p0) / hz / 30 * 100, (e1 - e0) / hz / 30 * 100, rss }' | tee -a "$out/report.txt"
}

episodes() { # an episode every $every s while the run lasts; every fourth discarded
  local i=0
  while kill -0 "$sup" 2>/dev/null; do
    "$bin/teleop" episode start --task "take $i of the long run" > /dev/null || true
    sleep $((every - 20))
    if ((i % 4 == 3)); then "$bin/teleop" episode discard > /dev/null || true
    else "$bin/teleop" episode stop > /dev/null || true; fi
    i=$((i + 1))
    sleep 20
  done
}
episodes &
eps=$!
sleep 20
sample "start (t = $(date +%T))"
sleep $((seconds - 20 - 30 - 30 - 40 > 0 ? seconds - 120 : 1))
sample "end (t = $(date +%T))"
wait "$sup" || true
kill "$eps" 2>/dev/null || true
"$home/venv-tools/bin/python" - "$rec" "$out/status.jsonl" <<'PY' | tee -a "$out/report.txt"
import json, sys
from mcap.reader import make_reader
counts, episodes = {}, {}
with open(sys.argv[1], "rb") as f:
    for _s, channel, message in make_reader(f).iter_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        if channel.topic == "/episode":
            e = json.loads(message.data)
            episodes[e["episode"]] = e["outcome"]
rows = [json.loads(l) for l in open(sys.argv[2])]
captured = sum(r["stages"]["camera"]["rate_hz"] * r.get("period_s", 1.0) for r in rows if r["stages"]["camera"].get("rate_hz"))
print(f"operator camera: {counts.get('/camera/color', 0)} frames written, ~{captured:.0f} captured "
      f"(from the status lines' rates); depth {counts.get('/camera/depth', 0)}")
kept = sum(1 for o in episodes.values() if o == "kept")
print(f"episodes: {len(episodes)} ({kept} kept, {sum(1 for o in episodes.values() if o == 'discarded')} discarded)")
PY
grep -E "frames missing|dropped" "$out/teleop.log" | tee -a "$out/report.txt" || echo "no frames dropped by the encoders" | tee -a "$out/report.txt"
echo "report: $out/report.txt"
