#!/usr/bin/env bash
# What watching costs the loop: the default scenario (six sails, 1 kHz,
# realtime) run ROUNDS times in each of three arms, interleaved and rotated
# round by round: `none` (no --live), `served` (--live, nobody connected) and
# `client` (--live with examples/python/live_client.py attached before the
# run starts). Prints, per arm, each run's completion and round-trip p99
# from its summary.json, and the medians; writes them as JSON
# (OUT/live-overhead.json) and as README's block (OUT/readme-block.md, the
# table and its sentence, generated from that JSON).
#
#   scripts/live-overhead.sh [ROUNDS=4] [TICKS=10000] [OUT=target/live-overhead]
#
# Not in CI: the figures are this machine's, under whatever else it runs
# (the load average is printed beside them).
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${1:-4}
TICKS=${2:-10000}
OUT=${3:-target/live-overhead}
cargo build --release --quiet
BIN=target/release/sailtow
PY=${PYTHON:-target/pyvenv/bin/python}
if ! "$PY" -c 'import websockets.sync.client' 2>/dev/null; then
  [ -x "$PY" ] || python3 -m venv target/pyvenv
  PY=target/pyvenv/bin/python
  "$PY" -m pip install --quiet --disable-pip-version-check 'websockets==15.0.1'
fi
rm -rf "$OUT"
mkdir -p "$OUT"
arms=(none served client)
for r in $(seq 1 "$ROUNDS"); do
  for k in 0 1 2; do
    arm=${arms[$(((r + k) % 3))]}
    dir="$OUT/$arm-$r"
    sets=(--set "loop.ticks=$TICKS")
    case $arm in
      none) "$BIN" run --quiet --out "$dir" "${sets[@]}" >/dev/null ;;
      served) "$BIN" run --quiet --out "$dir" "${sets[@]}" --live 127.0.0.1:0 >/dev/null 2>"$dir.err" ;;
      client)
        "$BIN" run --quiet --out "$dir" "${sets[@]}" --live 127.0.0.1:0 --live-wait-s 30 >/dev/null 2>"$dir.err" &
        pid=$!
        url=""
        for _ in $(seq 1 300); do
          url=$(grep -o 'ws://[^ )]*' "$dir.err" 2>/dev/null | head -1 || true)
          [ -n "$url" ] && break
          sleep 0.05
        done
        /usr/bin/time -f '%U %S %e' -o "$dir.client.time" \
          "$PY" examples/python/live_client.py "$url" --timeout-s 600 >"$dir.client.json"
        wait "$pid"
        ;;
    esac
    echo "round $r: $arm done (load $(cut -d' ' -f1 /proc/loadavg))" >&2
  done
done
python3 - "$OUT" "$ROUNDS" <<'EOF'
import json, os, statistics, sys
out, rounds = sys.argv[1], int(sys.argv[2])
res = {}
for arm in ["none", "served", "client"]:
    rows = []
    for r in range(1, rounds + 1):
        d = os.path.join(out, f"{arm}-{r}")
        s = json.load(open(os.path.join(d, "summary.json")))
        c = s["counts"]
        row = {"round": r, "completion": c["complete"] / c["ticks"], "rtt_p99_us": s["round_trip"]["p99_us"],
               "rtt_p50_us": s["round_trip"]["p50_us"], "missed": c["missed"], "ticks": c["ticks"]}
        cj = os.path.join(out, f"{arm}-{r}.client.json")
        if os.path.exists(cj):
            row["client_messages"] = sum(json.load(open(cj))["counts"].values())
            user, sys_, wall = map(float, open(os.path.join(out, f"{arm}-{r}.client.time")).read().split()[-3:])
            row["client_cpu_s"] = user + sys_
            row["client_wall_s"] = wall
        rows.append(row)
    res[arm] = {"runs": rows,
                "median_completion": statistics.median(x["completion"] for x in rows),
                "median_rtt_p99_us": statistics.median(x["rtt_p99_us"] for x in rows)}
json.dump(res, open(os.path.join(out, "live-overhead.json"), "w"), indent=1)
lines = ["| arm | completion per run | median | round-trip p99 per run [µs] | median |", "|---|---|---|---|---|"]
for arm, v in res.items():
    comp = " ".join(f"{x['completion'] * 100:.2f}" for x in v["runs"])
    p99 = " ".join(f"{x['rtt_p99_us']:.0f}" for x in v["runs"])
    lines.append(f"| {arm} | {comp} % | {v['median_completion'] * 100:.2f} % | {p99} | {v['median_rtt_p99_us']:.0f} |")
n, c = res["none"], res["client"]
msgs = [x.get("client_messages", 0) for x in c["runs"]]
cpu = [x["client_cpu_s"] for x in c["runs"]]
wall = [x["client_wall_s"] for x in c["runs"]]
lines.append("")
lines.append(
    f"With a client attached the median round-trip p99 was {c['median_rtt_p99_us']:.0f} µs against "
    f"{n['median_rtt_p99_us']:.0f} µs without --live ({c['median_rtt_p99_us'] / n['median_rtt_p99_us']:.2f}×), "
    f"and the median completion {c['median_completion'] * 100:.2f} % against {n['median_completion'] * 100:.2f} %; "
    f"the client received {min(msgs)}–{max(msgs)} messages per run and took {min(cpu):.2f}–{max(cpu):.2f} s "
    f"of CPU (user + sys) in {min(wall):.1f}–{max(wall):.1f} s."
)
print("\n".join(lines))
open(os.path.join(out, "readme-block.md"), "w").write("\n".join(lines) + "\n")
EOF
