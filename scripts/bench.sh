#!/usr/bin/env bash
# Regenerates BENCHMARKS.md: the machine, the exact commands, the results.
# Usage: scripts/bench.sh [DURATION_S]   (default 10 s per measurement and rate)
# Every figure BENCHMARKS.md states is written from this run's files by
# scripts/benchmarks-md.py.
# The bench runs three times: with the default scheduling; with the RT
# flags in $BENCH_RT (default: --rt-priority 10 --mlockall
# --cpu-dma-latency-us 0, what cyclictest asks for by default: SCHED_FIFO,
# locked memory, and idle CPUs that poll instead of halting; where they are
# not permitted each process warns and the run goes on, as the JSON
# records); and with everything on CPU 1.
# As root, the default-scheduling bench also measures the loop across two
# hosts (network namespaces) against bare Zenoh (--link; the bridge is built).
set -euo pipefail
cd "$(dirname "$0")/.."
dur="${1:-10}"
out=target/bench
rm -rf "$out"
mkdir -p "$out"
cargo build --release --bins
link=()
if [ "$(id -u)" = 0 ]; then
  cargo build --release -p sailtow-bridge
  link=(--link)
fi
bin=target/release/sailtow
"$bin" host-check > "$out/host.txt"
"$bin" bench --rate-hz 1000,10000 --duration-s "$dur" --rounds 8 --lockstep-ticks 50000 "${link[@]}" \
  --json "$out/bench.json" --plot docs/img/bench.svg --out "$out/runs" > "$out/bench.txt" 2> "$out/bench.log"
rt="${BENCH_RT:---rt-priority 10 --mlockall --cpu-dma-latency-us 0}"
# shellcheck disable=SC2086
"$bin" bench --rate-hz 1000,10000 --duration-s "$dur" --rounds 8 --lockstep-ticks 50000 $rt \
  --json "$out/bench-rt.json" --plot docs/img/bench-rt.svg --out "$out/runs-rt" > "$out/bench-rt.txt" 2> "$out/bench-rt.log"
# Everything on one CPU (default scheduling): the layout the figures below point to.
one="--cpu-affinity 1"
# shellcheck disable=SC2086
"$bin" bench --rate-hz 1000,10000 --duration-s "$dur" --rounds 8 --lockstep-ticks 50000 $one \
  --json "$out/bench-one-cpu.json" --plot docs/img/bench-one-cpu.svg --out "$out/runs-one-cpu" > "$out/bench-one-cpu.txt" 2> "$out/bench-one-cpu.log"
# Where a tick's time goes: the same loop in four process layouts.
python3 scripts/where-time-goes.py "$bin" "$out/layouts" 30000 30000 > "$out/layouts.md"
# The simulation five times: the median is the figure (one run is noisy).
for k in 1 2 3 4 5; do "$bin" sim --quiet --out "$out/sim-$k" > /dev/null; done
python3 - "$out" > "$out/sim.json" <<'PYEOF'
import json, statistics, sys
runs = [json.load(open(f"{sys.argv[1]}/sim-{k}/summary.json")) for k in range(1, 6)]
speeds = sorted(r["sail_steps_per_s"] for r in runs)
print(json.dumps({"sail_steps_per_s": statistics.median(speeds), "runs": speeds, "sail_steps": runs[0]["sail_steps"]}))
PYEOF
# Zero allocation: the counting-allocator test, its counts printed.
cargo test --release --locked --test alloc -- --nocapture --test-threads 1 2>&1 \
  | grep -E "^(lockstep|realtime).*heap allocations in|^test result" > "$out/alloc.txt" || true
# Criterion prints long names on a line of their own: join each name with its time.
cargo bench --bench core 2>/dev/null \
  | awk '/time:/ { t=$0; sub(/^.*time:/, "time:", t); if ($1 != "time:") name=$1; printf "%-44s %s\n", name, t; next } NF==1 { name=$1 }' \
  > "$out/criterion.txt" || true
python3 scripts/benchmarks-md.py "$out" "$dur" "$rt" "$one" > BENCHMARKS.md
echo "BENCHMARKS.md written"
