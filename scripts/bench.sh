#!/usr/bin/env bash
# Regenerates BENCHMARKS.md: the machine, the exact commands, the results.
# Usage: scripts/bench.sh [DURATION_S]   (default 20 s per measurement and rate)
# The bench runs twice: with the default scheduling, and with the RT flags
# in $BENCH_RT (default: --rt-priority 10 --mlockall; where they are not
# permitted each process warns and the run goes on, as the summary records).
set -euo pipefail
cd "$(dirname "$0")/.."
dur="${1:-20}"
out=target/bench
mkdir -p "$out"
cargo build --release --bins
bin=target/release/sailtow
"$bin" host-check > "$out/host.txt"
"$bin" bench --rate-hz 1000,10000 --duration-s "$dur" --rounds 2 --lockstep-ticks 50000 \
  --json "$out/bench.json" --plot docs/img/bench.svg --out "$out/runs" > "$out/bench.txt" 2> "$out/bench.log"
rt="${BENCH_RT:---rt-priority 10 --mlockall}"
# shellcheck disable=SC2086
"$bin" bench --rate-hz 1000,10000 --duration-s "$dur" --rounds 2 --lockstep-ticks 50000 $rt \
  --json "$out/bench-rt.json" --plot docs/img/bench-rt.svg --out "$out/runs-rt" > "$out/bench-rt.txt" 2> "$out/bench-rt.log"
# Everything on one CPU (default scheduling): the layout the figures below point to.
one="--cpu-affinity 1"
# shellcheck disable=SC2086
"$bin" bench --rate-hz 1000,10000 --duration-s "$dur" --rounds 2 --lockstep-ticks 50000 $one \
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
sim_speed=$(python3 -c "import json;d=json.load(open('$out/sim.json'));r=d['runs'];print(f\"{d['sail_steps_per_s']:.3e} sail-steps/s, the median of 5 runs of {d['sail_steps']} sail-steps (all: {', '.join(f'{x:.3e}' for x in r)})\")")
# Zero allocation: the counting-allocator test, its counts printed.
cargo test --release --locked --test alloc -- --nocapture --test-threads 1 2>&1 \
  | grep -E "^(lockstep|realtime).*heap allocations in|^test result" > "$out/alloc.txt" || true
# Criterion prints long names on a line of their own: join each name with its time.
cargo bench --bench core 2>/dev/null \
  | awk '/time:/ { t=$0; sub(/^.*time:/, "time:", t); if ($1 != "time:") name=$1; printf "%-44s %s\n", name, t; next } NF==1 { name=$1 }' \
  > "$out/criterion.txt" || true
targets=$(python3 - "$out/bench.json" "$out/sim.json" "$out/criterion.txt" "$out/bench-rt.json" "$out/bench-one-cpu.json" "$out/alloc.txt" <<'PYEOF'
import json, re, sys
b = json.load(open(sys.argv[1])); sim = json.load(open(sys.argv[2]))
crit = open(sys.argv[3]).read()
alloc = open(sys.argv[6]).read()
brt = json.load(open(sys.argv[4]))
bone = json.load(open(sys.argv[5]))
def ok(c): return "reached" if c else "**not reached**"
def ok_one(c): return "(reached with one process)" if c else "(not reached with one process)"
rows = []
for label, bb in (("", b), (" — SCHED_FIFO", brt), (" — all on CPU 1", bone)):
    r = {x["rate_hz"]: x for x in bb["rates"]}
    if 1000.0 in r:
        x = r[1000.0]
        rows.append((f"1 kHz full loop: round-trip p99 within 10 % of the IPC floor{label}", f"{x['full_over_ipc_floor_p99']:.2f} × the floor", ok(x['full_over_ipc_floor_p99'] <= 1.1)))
        rows.append((f"1 kHz full loop: ≥ 99.9 % of ticks complete in time{label}", f"{100*x['full_loop']['complete_fraction']:.2f} %", ok(x['full_loop']['complete_fraction'] >= 0.999)))
    if 10000.0 in r:
        x = r[10000.0]
        rows.append((f"10 kHz full loop: ≥ 99.5 % of ticks complete in time{label}", f"{100*x['full_loop']['complete_fraction']:.2f} %", ok(x['full_loop']['complete_fraction'] >= 0.995)))
    l = bb["lockstep"]["lockstep_ipc_ticks_per_s"]
    rows.append((f"lockstep over iceoryx2, 6 sail processes: ≥ 30,000 ticks/s{label}", f"{l:.0f} ticks/s", ok(l >= 30000)))
    # The change proposed: one controller process for all sails (not the
    # target's layout, so not a verdict on it).
    if 10000.0 in r:
        x = r[10000.0]["full_loop_one_process"]
        rows.append((f"10 kHz, one process for the 6 sails instead: ≥ 99.5 % complete{label}", f"{100*x['complete_fraction']:.2f} %", ok_one(x['complete_fraction'] >= 0.995)))
    l1 = bb["lockstep"]["lockstep_ipc_one_process_ticks_per_s"]
    rows.append((f"lockstep, one process for the 6 sails instead: ≥ 30,000 ticks/s{label}", f"{l1:.0f} ticks/s", ok_one(l1 >= 30000)))
def crit_ms(name):
    # The median of a criterion line "name time: [lo unit mid unit hi unit]", in ms.
    m = re.search(re.escape(name) + r"\s+time:\s+\[\S+ \S+ (\S+) (\S+)", crit)
    if not m:
        return None
    return float(m.group(1)) * {"ns": 1e-6, "µs": 1e-3, "ms": 1.0, "s": 1e3}[m.group(2)]
s = sim["sail_steps_per_s"]
c = crit_ms("sim/loose_2_days_6_sails_full")
if c is not None:
    # The simulation itself (criterion, no files written) is what the target is about;
    # the `sailtow sim` command's figure, which also writes its files, is shown beside it.
    cs = sim["sail_steps"] / (c * 1e-3)
    rows.append(("in-process simulation: ≥ 5 million sail-steps/s (full, RK4, one core)", f"{cs/1e6:.2f} M sail-steps/s (criterion, the simulation alone); {s/1e6:.2f} M with `sailtow sim` writing its files (median of 5)", ok(cs >= 5e6)))
else:
    rows.append(("in-process simulation: ≥ 5 million sail-steps/s (full, RK4, one core)", f"{s/1e6:.2f} M sail-steps/s (`sailtow sim`, median of 5)", ok(s >= 5e6)))
v = crit_ms("deflection_8y_daily_output")
if v is not None:
    rows.append(("8-year deflection: ≤ 20 ms", f"{v:.1f} ms (daily output)", ok(v <= 20.0)))
counts = re.findall(r"((?:lockstep|realtime)[^:]*): heap allocations in (\d+) steady-state ticks: plant (\d+), sail (\d+)", alloc, re.M)
if counts:
    zero = all(p == "0" and q == "0" for _, _, p, q in counts)
    rows.append(("0 heap allocations in a steady-state tick of the plant and of a sail (10,000 ticks)", "; ".join(f"{m}: plant {p}, sail {q}" for m, _, p, q in counts), ok(zero)))
else:
    rows.append(("0 heap allocations in a steady-state tick of the plant and of a sail (10,000 ticks)", "the test did not run", ok(False)))
print("| target | measured | |")
print("|---|---|---|")
for a, c, d in rows:
    print(f"| {a} | {c} | {d} |")
PYEOF
)
{
  echo "# sailtow benchmarks"
  echo
  echo "Regenerate with \`scripts/bench.sh [DURATION_S]\` (this file, \`docs/img/bench.svg\`, \`target/bench/\`)."
  echo "Measured on $(date -u +%Y-%m-%d) with $(rustc --version). The machine is shared and noisy:"
  echo "compare figures only within one run, which is why \`sailtow bench\` interleaves its measurements."
  echo
  echo "## The machine"
  echo
  echo '```text'
  cat "$out/host.txt"
  echo '```'
  echo
  echo "## Targets"
  echo
  echo "$targets"
  echo
  echo "Reading the figures. The loop's own code is a small part of a tick. The physics of six"
  echo "sails takes about 1.5 µs, the loose law's controls 0.1 µs and the tight law's under 2 µs."
  echo "What costs is waking processes. With a process per sail, each tick wakes every sail once and"
  echo "the plant two or three times. Each wake-up costs three things:"
  echo "- a round of iceoryx2 event syscalls on a unix datagram socket (fcntl, setsockopt, recvfrom,"
  echo "  sendto);"
  echo "- a context switch between address spaces;"
  echo "- when the woken process is on the other CPU, an inter-processor interrupt, which in this"
  echo "  virtual machine is a VM exit."
  echo
  echo "[Where a tick's time goes](#where-a-ticks-time-goes) measures this. Most of the CPU a lockstep"
  echo "tick uses is system time. Threads over crossbeam in one process do about 4× better than seven"
  echo "processes: a switch within one address space is cheaper, and crossbeam spins briefly before it"
  echo "parks."
  echo
  echo "So 10 kHz and 30,000 lockstep ticks/s are out of reach with a process per sail on these two"
  echo "cores, whatever the physics costs (full / IPC floor ≈ 1). What reaches them is fewer processes"
  echo "to wake, and no wake-ups across CPUs:"
  echo "- \`loop.sail_processes = \"one\"\` runs one controller process for all sails. Each tick then"
  echo "  wakes it once and the plant once."
  echo "- \`--cpu-affinity 1\` keeps both processes on one CPU."
  echo
  echo "The \"one process\" rows (the tables and the section"
  echo "[Everything on one CPU](#everything-on-one-cpu)) show that layout. The"
  echo "targets themselves name 6 sail processes, so they are judged on that layout alone."
  echo
  echo "SCHED_FIFO (the second run below, \`--rt-priority 10 --mlockall\`) removes most of the"
  echo "preemption by other work inside this machine. It cannot remove the host's: when the host is"
  echo "busy, the timer floor's p99 rises above 100 µs and the 1 kHz completion target can be missed under both"
  echo "policies. SCHED_FIFO met both 1 kHz targets on 2026-12-12 (p99 at 1.09 × the floor, 99.92 % complete) and"
  echo "on 2026-12-15 (1.02 ×, 99.92 %). Under SCHED_OTHER even the bare timer's wake-ups were in time"
  echo "for only 99.79 % of 1 kHz ticks on 2026-12-15: the 99.9 % target is below this host's own floor there."
  echo
  echo "Two sources of periodic late ticks were found with \`perf sched timehist\` and removed or"
  echo "named. sailtow's own: copying and resetting the interval histograms on the tick thread at"
  echo "each report (now a swap; the writer thread runs SCHED_IDLE), and the orchestrator reading"
  echo "/proc once a second (now only in a process's first 0.5 s). The machine's: a DAMON"
  echo "\`kdamond\` kernel thread that wakes every 0.51 s and runs up to 1.1 ms on a CPU."
  echo "\`sailtow host-check\` counts those threads (above). Three 10 s runs of \`sailtow run\`"
  echo "at 1 kHz on 2026-12-15 were 99.46–99.56 % complete with it and 99.58–99.80 % after"
  echo "\`echo off > /sys/kernel/mm/damon/admin/kdamonds/0/state\` (set back to \`on\` after);"
  echo "the figures in this file are with it on, as the machine comes."
  echo
  echo "The in-process simulation is bound by the per-sail accelerations, where the tidal term's"
  echo "factor is a short series, and by two Kepler solves per RK4 step."
  echo
  echo "## The loop against its floors"
  echo
  echo "\`target/release/sailtow bench --rate-hz 1000,10000 --duration-s $dur --rounds 2 --lockstep-ticks 50000 --json target/bench/bench.json --plot docs/img/bench.svg\`"
  echo
  echo '```text'
  cat "$out/bench.txt"
  echo '```'
  echo
  echo "![round trip against its floors](docs/img/bench.svg)"
  echo
  echo "## The same under SCHED_FIFO"
  echo
  echo "\`target/release/sailtow bench --rate-hz 1000,10000 --duration-s $dur --rounds 2 --lockstep-ticks 50000 $rt --json target/bench/bench-rt.json --plot docs/img/bench-rt.svg\` (every process applies the flags to itself; summary.json of each run records what /proc said):"
  echo
  echo '```text'
  cat "$out/bench-rt.txt"
  echo '```'
  echo
  echo "![round trip against its floors under SCHED_FIFO](docs/img/bench-rt.svg)"
  echo
  echo "## Everything on one CPU"
  echo
  echo "\`target/release/sailtow bench --rate-hz 1000,10000 --duration-s $dur --rounds 2 --lockstep-ticks 50000 $one --json target/bench/bench-one-cpu.json --plot docs/img/bench-one-cpu.svg\` (the bench process, the plant and every sail process on CPU 1, default scheduling). Adding SCHED_FIFO here is worse at 10 kHz: seven FIFO processes that keep one CPU busy run into the kernel's RT throttling (\`sched_rt_runtime_us\` = 950000 of 1000000, so they are stopped for 50 ms of every second). Measured on 2026-12-14, that gave an IPC-floor p99 of 37 ms."
  echo
  echo '```text'
  cat "$out/bench-one-cpu.txt"
  echo '```'
  echo
  echo "![round trip against its floors, everything on CPU 1](docs/img/bench-one-cpu.svg)"
  echo
  echo "## Where a tick's time goes"
  echo
  echo "\`scripts/where-time-goes.py target/release/sailtow target/bench/layouts 30000 30000\`:"
  echo "the default scenario in lockstep (30,000 ticks) and at 10 kHz (30,000 ticks, default"
  echo "scheduling), in four process layouts. CPU and context switches are those of all the run's"
  echo "processes, per tick, from getrusage(RUSAGE_CHILDREN). They include the start-up and the final"
  echo "writes, a few µs per tick."
  echo
  cat "$out/layouts.md"
  echo
  echo "## In-process simulation"
  echo
  echo "\`target/release/sailtow sim\` (the 2-day loose example, full dynamics, RK4, 6 sails, one core, writing its"
  echo "trajectory, events and plots): $sim_speed"
  echo
  echo "## Zero allocation"
  echo
  echo "\`cargo test --release --test alloc -- --nocapture\`: a counting global allocator around the"
  echo "plant's and a sail's loops (threads of one process over real iceoryx2 shared memory), counting"
  echo "from tick 1,000 to tick 11,000. iceoryx2 0.10's own per-sample allocation is pooled by"
  echo "sailtow's service variant (\`src/node/pool.rs\`), and the realtime plant waits on its own"
  echo "epoll set instead of a WaitSet, which allocates per wake-up."
  echo
  echo '```text'
  cat "$out/alloc.txt"
  echo '```'
  echo
  echo "## Criterion benches of the pure core"
  echo
  echo "\`cargo bench --bench core\` (median with the 95 % interval):"
  echo
  echo '```text'
  cat "$out/criterion.txt"
  echo '```'
} > BENCHMARKS.md
echo "BENCHMARKS.md written"
