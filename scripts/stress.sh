#!/usr/bin/env bash
# Looks for native crashes under stress (not part of the tests; issue 25): the four task demos
# over many seeds, with the second core kept busy and the robot cameras rendered at their
# highest rate, each run's summary kept. Reports, per task, the runs, the successes and every
# stage death by kind (a crash report means a native crash: SIGSEGV and the like), and writes
# the same as JSON.
#
# Usage: scripts/stress.sh [SEEDS] [TASK...]   (default: 10 seeds of pick-and-place,
#        peg-in-hole, dual-arm and drawer); the summaries and the report go to
#        $RGBD_TELEOP_HOME/runs/stress-<time>/.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
seeds=${1:-10}
shift || true
tasks=("$@")
((${#tasks[@]})) || tasks=(pick-and-place peg-in-hole dual-arm drawer)
home=${RGBD_TELEOP_HOME:-$HOME/.cache/rgbd-teleop}
bin=${CARGO_TARGET_DIR:-target}/release
[[ -x $bin/teleop ]] || { echo "build first: cargo build --release --workspace" >&2; exit 1; }
out=$home/runs/stress-$(date +%s)
mkdir -p "$out"
cat > "$out/teleop.toml" <<EOF
[supervisor]
domain = "stress_$$"

[arm]
render = true
render_rate_hz = 60.0
EOF
# the other core, busy for the whole run
busy() { while :; do :; done; }
busy &
hog=$!
trap 'kill $hog 2>/dev/null || true' EXIT
echo "stress: ${#tasks[@]} tasks x $seeds seeds, render 60 Hz, one core busy; summaries in $out" >&2
for task in "${tasks[@]}"; do
  for seed in $(seq 1 "$seeds"); do
    name=$task-seed$seed
    start=$(date +%s)
    if "$bin/teleop" demo --task "$task" --seed "$seed" --console off --no-images \
      --config "$out/teleop.toml" --json "$out/$name.json" --record "$out/$name.mcap" \
      > /dev/null 2> "$out/$name.log"; then
      status=ok
    else
      status="exit $?"
    fi
    rm -f "$out/$name.mcap"
    echo "$name: $status in $(($(date +%s) - start)) s" >&2
  done
done
python3 - "$out" <<'EOF'
import glob, json, os, sys
out = sys.argv[1]
rows, deaths = {}, []
for path in sorted(glob.glob(os.path.join(out, "*-seed*.json"))):
    name = os.path.basename(path)[:-5]
    task = name.rsplit("-seed", 1)[0]
    s = json.load(open(path))
    r = rows.setdefault(task, {"runs": 0, "success": 0, "deaths": 0, "native_crashes": 0})
    r["runs"] += 1
    r["success"] += bool(s["task"]["success"])
    for d in s["stage_deaths"]:
        r["deaths"] += 1
        r["native_crashes"] += isinstance(d.get("crash_report"), str)
        deaths.append({"run": name, **d})
failed = sorted(os.path.basename(p)[:-4] for p in glob.glob(os.path.join(out, "*-seed*.log"))
                if not os.path.exists(p[:-4] + ".json"))
report = {"tasks": rows, "deaths": deaths, "runs_without_summary": failed}
json.dump(report, open(os.path.join(out, "report.json"), "w"), indent=2)
print(f"{'task':16} {'runs':>5} {'success':>8} {'deaths':>7} {'native':>7}")
for t, r in rows.items():
    print(f"{t:16} {r['runs']:5} {r['success']:8} {r['deaths']:7} {r['native_crashes']:7}")
for d in deaths:
    print(f"  {d['run']}: {d['program']} at {d['at_s']:.1f} s: {d['status']}; {d['last_error']}\n{d.get('crash_report') or ''}")
if failed:
    print("runs that wrote no summary:", ", ".join(failed))
print(f"report: {os.path.join(out, 'report.json')}")
EOF
