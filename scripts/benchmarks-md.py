#!/usr/bin/env python3
"""Writes BENCHMARKS.md from the files scripts/bench.sh leaves in its
output folder. Every sentence that states a figure is made here from the
bench JSON (or the other measured files) of that run; the fixed text only
explains what is measured and how.

Usage: benchmarks-md.py OUT_DIR DURATION_S RT_FLAGS ONE_FLAGS > BENCHMARKS.md
"""
import datetime
import json
import re
import subprocess
import sys

out, dur, rt_flags, one_flags = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4]


def load(name):
    with open(f"{out}/{name}") as f:
        return json.load(f)


def text(name):
    try:
        with open(f"{out}/{name}") as f:
            return f.read().rstrip("\n")
    except FileNotFoundError:
        return f"({name} was not written)"


# The realtime bench's label says what was in force: a CPU latency request
# of 0 µs (the bench process held it for the whole bench, as its JSON
# records) makes idle CPUs poll instead of halting.
rt_settings = load("bench-rt.json").get("realtime_settings", {})
rt_label = "SCHED_FIFO" + (", idle CPUs polling" if rt_settings.get("cpu_latency_target_us") == 0 else "")
benches = [
    ("default scheduling", "bench", ""),
    (rt_label, "bench-rt", rt_flags),
    ("everything on CPU 1", "bench-one-cpu", one_flags),
]
b = {key: load(f"{key}.json") for _, key, _ in benches}


def spoken(label):
    # A bench's label inside a sentence ("With the default scheduling, …").
    return "the " + label if label == "default scheduling" else label

sim = load("sim.json")
layouts = load("layouts/where-time-goes.json")
crit = text("criterion.txt")
alloc = text("alloc.txt")
rustc = subprocess.run(["rustc", "--version"], capture_output=True, text=True).stdout.strip()
today = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d")


def rate(bb, hz):
    return next((r for r in bb["rates"] if r["rate_hz"] == hz), None)


def verdict(ok):
    return "met" if ok else "**not met**"


def f2(x):
    return "–" if x is None else f"{x:.3f}"


def pct(x):
    return f"{100 * x:.2f} %"


def rounds(v, fmt="{:.3f}"):
    return ", ".join("–" if x is None else fmt.format(x) for x in v)


def crit_ms(name):
    # The median of a criterion line "name time: [lo unit mid unit hi unit]", in ms.
    m = re.search(re.escape(name) + r"\s+time:\s+\[\S+ \S+ (\S+) (\S+)", crit)
    if not m:
        return None
    return float(m.group(1)) * {"ns": 1e-6, "µs": 1e-3, "us": 1e-3, "ms": 1.0, "s": 1e3}[m.group(2)]


# ---- the targets -----------------------------------------------------------
rows = []
def resolved_verdict(x, ok, target, aa):
    # A ratio to the floor closer to its target than the floor of its layout came to itself in the
    # same run (library_floor.against_itself or one_process_against_itself, its median's distance
    # from 1) is not resolved.
    if x is None:
        return verdict(False)
    if aa is not None and abs(x - target) <= abs(aa - 1.0):
        return f"not resolved: within {abs(aa - 1.0):.3f} of the target, as far as the floor came from itself"
    return verdict(ok)


for label, key, _ in benches:
    bb = b[key]
    lf = bb["library_floor"]
    tg = bb["targets"]
    tl, tc, tp = tg["lockstep_at_least"], tg["cpu_at_most"], tg["p99_at_most"]
    for who, r, aa in (("6 sail processes", bb["full_over_library_floor"], lf.get("against_itself") or {}),
                       ("one sail process", bb["one_process_over_library_floor"], lf.get("one_process_against_itself") or {})):
        rows.append((f"lockstep ticks/s ≥ {tl:.2f} × the library floor, {who} ({label})",
                     f"{f2(r['lockstep'])} × (rounds: {rounds(r['per_round_lockstep'])})",
                     resolved_verdict(r["lockstep"], r["lockstep"] is not None and r["lockstep"] >= tl, tl, aa.get("lockstep"))))
        rows.append((f"CPU per lockstep tick ≤ {tc:.2f} × the library floor, {who} ({label})",
                     f"{f2(r['cpu'])} × (rounds: {rounds(r['per_round_cpu'])})",
                     resolved_verdict(r["cpu"], r["cpu"] is not None and r["cpu"] <= tc, tc, aa.get("cpu"))))
        p = r["p99_1khz"]
        rows.append((f"1 kHz uncensored round-trip p99 ≤ {tp:.2f} × the library floor's, {who} ({label})",
                     f"{f2(p)} × (rounds: {rounds(r.get('per_round_p99_1khz', []))}; of the rounds pooled: "
                     f"{f2(r.get('p99_1khz_pooled'))} ×)",
                     resolved_verdict(p, p is not None and p <= tp, tp, aa.get("p99_1khz"))))
for label, key, _ in benches:
    bb = b[key]
    x = rate(bb, 1000.0)
    if x:
        rows.append((f"1 kHz full loop: ≥ 99.9 % of ticks complete ({label})", pct(x["full_loop"]["complete_fraction"]),
                     verdict(x["full_loop"]["complete_fraction"] >= 0.999)))
    x = rate(bb, 10000.0)
    if x:
        rows.append((f"10 kHz full loop: ≥ 99.5 % of ticks complete ({label})", pct(x["full_loop"]["complete_fraction"]),
                     verdict(x["full_loop"]["complete_fraction"] >= 0.995)))
    l = bb["lockstep"]["lockstep_ipc_ticks_per_s"]
    rows.append((f"lockstep over iceoryx2, 6 sail processes: ≥ 30,000 ticks/s ({label})", f"{l:.0f} ticks/s", verdict(l >= 30000)))
c = crit_ms("sim/loose_2_days_6_sails_full")
s = sim["sail_steps_per_s"]
if c is not None:
    cs = sim["sail_steps"] / (c * 1e-3)
    rows.append(("in-process simulation: ≥ 5 million sail-steps/s (full, RK4, one core)",
                 f"{cs / 1e6:.2f} M sail-steps/s (criterion, the simulation alone); {s / 1e6:.2f} M with `sailtow sim` writing its files (median of 5)",
                 verdict(cs >= 5e6)))
else:
    rows.append(("in-process simulation: ≥ 5 million sail-steps/s (full, RK4, one core)",
                 f"{s / 1e6:.2f} M sail-steps/s (`sailtow sim`, median of 5)", verdict(s >= 5e6)))
v = crit_ms("deflection_8y_daily_output")
rows.append(("8-year deflection: ≤ 20 ms", "not measured" if v is None else f"{v:.1f} ms (daily output)",
             verdict(v is not None and v <= 20.0)))
counts = re.findall(r"((?:lockstep|realtime)[^:]*): heap allocations in (\d+) steady-state ticks: plant (\d+), sail (\d+)", alloc, re.M)
if counts:
    zero = all(p == "0" and q == "0" for _, _, p, q in counts)
    rows.append(("0 heap allocations in a steady-state tick of the plant and of a sail",
                 "; ".join(f"{m}: plant {p}, sail {q} in {n} ticks" for m, n, p, q in counts), verdict(zero)))
else:
    rows.append(("0 heap allocations in a steady-state tick of the plant and of a sail", "the test did not run", verdict(False)))

lk = b["bench"].get("link")
if lk:
    rows.append((f"across two hosts: link round-trip p99 ≤ {lk['goal_p99_ratio']} × a bare Zenoh ping-pong's, the same payloads "
                 "between the same hosts (default scheduling)",
                 f"{lk['round_trip_over_floor_p99']:.2f} × (rounds: {rounds([r['round_trip_over_floor_p99'] for r in lk['rounds']], '{:.2f}')})",
                 verdict(lk["goal_met"])))
    one = lk.get("one_process")
    if one:
        rows.append((f"across two hosts: link round-trip p99 ≤ {lk['goal_p99_ratio']} × a bare Zenoh ping-pong's, one sail process "
                     "on the sail host, as the floor has one process answering (default scheduling)",
                     f"{one['round_trip_over_floor_p99']:.2f} × (rounds: "
                     f"{rounds([r['one_process']['round_trip_over_floor_p99'] for r in lk['rounds']], '{:.2f}')})",
                     verdict(one["goal_met"])))
    ib = lk.get("in_bridge")
    if ib:
        rows.append((f"across two hosts: link round-trip p99 ≤ {lk['goal_p99_ratio']} × a bare Zenoh ping-pong's, the sails "
                     "answered inside the sail host's bridge (`sailtow sails --in-bridge`), as the floor's pongs are answered "
                     "from Zenoh's callback (default scheduling)",
                     f"{ib['round_trip_over_floor_p99']:.2f} × (rounds: "
                     f"{rounds([r['in_bridge']['round_trip_over_floor_p99'] for r in lk['rounds']], '{:.2f}')})",
                     verdict(ib["goal_met"])))
else:
    rows.append(("across two hosts: link round-trip p99 ≤ 1.2 × a bare Zenoh ping-pong's", "not measured (bench --link needs root)",
                 verdict(False)))

# ---- sentences from the default run ---------------------------------------
d = b["bench"]
ls, lf = d["lockstep"], d["library_floor"]
full, one, thr = ls["full_loop"], ls["full_loop_one_process"], ls["threads_loop"]
fl, fl1 = lf, lf["one_process"]
n_ticks = ls["ticks"]
short = max(n_ticks // 10, 10)
sys_s = lambda x: "–" if x is None else f"{x:.1f}"
reading = [
    f"In the default-scheduling run, one lockstep tick of the full loop with 6 sail processes took "
    f"{full['cpu_us_per_tick']:.1f} µs of CPU over all its processes, {full['ctx_switches_per_tick']:.2f} context switches "
    f"and {sys_s(full['syscalls_per_tick'])} syscalls; the library floor, with the same processes and messages, took "
    f"{fl['cpu_us_per_tick']:.1f} µs, {fl['ctx_switches_per_tick']:.2f} switches and {sys_s(fl['syscalls_per_tick'])} syscalls.",
    f"With one sail process for all six sails, the full loop took {one['cpu_us_per_tick']:.1f} µs, "
    f"{one['ctx_switches_per_tick']:.2f} switches and {sys_s(one['syscalls_per_tick'])} syscalls per tick, and the floor in "
    f"that layout {fl1['cpu_us_per_tick']:.1f} µs, {fl1['ctx_switches_per_tick']:.2f} switches and {sys_s(fl1['syscalls_per_tick'])} syscalls.",
    f"The same full loop on threads over crossbeam in one process took {thr['cpu_us_per_tick']:.1f} µs and "
    f"ran {thr['lockstep_ticks_per_s']:.0f} ticks/s, against {full['lockstep_ticks_per_s']:.0f} ticks/s over iceoryx2 with 6 sail processes "
    f"and {one['lockstep_ticks_per_s']:.0f} with one.",
]
x1 = rate(d, 1000.0)
if x1:
    rt1 = rate(b["bench-rt"], 1000.0)
    reading.append(
        f"At 1 kHz the bare timer's wake-up lateness had a p99 of {x1['timer_floor']['p99_us']:.1f} µs under the default "
        f"scheduling" + (f" and {rt1['timer_floor']['p99_us']:.1f} µs under {rt_label}" if rt1 else "")
        + f"; over all rounds pooled, the library floor's round trip had a p99 of {x1['library_floor']['p99_us']:.1f} µs "
        f"and the full loop's {x1['full_loop']['p99_us']:.1f} µs ({x1['full_over_library_floor_p99_pooled']:.2f} ×), "
        f"while the median of the rounds' own ratios was {x1['full_over_library_floor_p99']:.2f} × (the library floor "
        f"per round: {rounds(x1['library_floor']['per_round_p99_us'], '{:.0f}')} µs; the full loop: "
        f"{rounds(x1['full_loop']['per_round_p99_us'], '{:.0f}')} µs)."
    )


def node_code(bb, label):
    # sailtow's own node code (the IPC floor in lockstep) against the library floor.
    r, r1 = bb.get("ipc_floor_over_library_floor"), bb.get("ipc_floor_one_process_over_library_floor")
    if not r or not r1:
        return None
    ls = bb["lockstep"]
    full, one, ip, ip1 = ls["full_loop"], ls["full_loop_one_process"], ls["ipc_floor"], ls["ipc_floor_one_process"]
    return (f"With {label}, sailtow's own plant and sail code with trivial compute (the IPC floor: no dynamics, no law) "
            f"ran at {f2(r['lockstep'])} × the library floor's lockstep ticks/s with {f2(r['cpu'])} × its CPU per tick "
            f"with 6 sail processes (rounds: {rounds(r['per_round_lockstep'])}; {rounds(r['per_round_cpu'])}), and at "
            f"{f2(r1['lockstep'])} × with {f2(r1['cpu'])} × with one sail process. Per tick the IPC floor took "
            f"{ip['cpu_us_per_tick']:.1f} µs of CPU and the full loop {full['cpu_us_per_tick']:.1f} µs with 6 sail processes; "
            f"{ip1['cpu_us_per_tick']:.1f} and {one['cpu_us_per_tick']:.1f} µs with one."
            + (f" At 1 kHz the IPC floor's round-trip p99 was {f2(r['p99_1khz'])} × the library floor's with 6 sail "
               f"processes and {f2(r1['p99_1khz'])} × with one."
               if r.get("p99_1khz") is not None and r1.get("p99_1khz") is not None else ""))


for key, label in (("bench", "the default scheduling"), ("bench-one-cpu", "everything on CPU 1 (no wake-up crosses CPUs)")):
    sentence = node_code(b[key], label)
    if sentence:
        reading.append(sentence)


def preemptions(bb, label):
    # Involuntary context switches per lockstep tick: whether a hand-over to the peer preempts the waker.
    ls, lf = bb["lockstep"], bb["library_floor"]
    loops = (ls["full_loop"], lf, ls["full_loop_one_process"], lf["one_process"])
    key = "involuntary_switches_per_tick"
    if any(key not in x for x in loops):
        return None
    full, fl, one, fl1 = (x[key] for x in loops)
    return (f"With {label}, {full:.2f} of the full loop's context switches per lockstep tick were involuntary against "
            f"{fl:.2f} of the library floor's with 6 sail processes, and {one:.2f} against {fl1:.2f} with one.")


said = [x for x in (preemptions(b[key], spoken(label)) for label, key, _ in benches) if x]
if said:
    reading.extend(said)
    reading.append("An involuntary switch is a process preempted while it could still run. On one CPU, a hand-over in "
                   "which the woken process preempts the one that woke it leaves the waker "
                   "runnable: it is not woken back, and the tick has one sleep and one wake-up fewer (ARCHITECTURE.md, on "
                   "how the writer threads are scheduled, has a case where that pattern was lost).")


def compute_room(bb, label):
    # The pure core's compute per tick and the best ratios it leaves any node code.
    c = bb.get("compute")
    if not c:
        return None
    bn, b1 = c["bound"], c["bound_one_process"]
    full, one = bb["full_over_library_floor"], bb["one_process_over_library_floor"]
    tg = bb["targets"]

    def reach(bd, measured):
        # A loop measured beyond a bound shows that bound's premise (that
        # much compute on the tick's path, that cold) did not hold here.
        beats = [f"{w} {x:.3f}" for w, x, o in (
            ("lockstep", measured["lockstep"], measured["lockstep"] > bd["lockstep_at_most"]),
            ("CPU", measured["cpu"], bd["cpu_at_least"] is not None and measured["cpu"] < bd["cpu_at_least"])) if o]
        if beats:
            return (f"the full loop measured {' and '.join(beats)}, beyond it: its compute did not all run on the "
                    "tick's path as timed")
        out = [w for w, o in (("lockstep", bd["lockstep_at_most"] < tg["lockstep_at_least"]),
                              ("CPU", bd["cpu_at_least"] is not None and bd["cpu_at_least"] > tg["cpu_at_most"])) if o]
        return ("within reach of both targets" if not out
                else f"beyond the {' and '.join(out)} target{'s' if len(out) > 1 else ''} whatever the node code")
    return (f"With {label}, the pure core's compute per lockstep tick, timed warm in the bench's own process after each "
            f"round's loops, was {c['step_us']:.2f} µs for the plant's step of all sails (rounds: {rounds(c['per_round_step_us'], '{:.2f}')}), "
            + (f"{c['score_us']:.2f} µs for its scoring of the formation, " if "score_us" in c else "")
            + f"and {c['law_one_process_us']:.2f} µs for the law of all sails in one process, {c['law_per_sail_us']:.2f} µs with a process per sail. "
            f"The library floor does none of it; added to its figures, the compute leaves any node code at best a lockstep ratio of "
            f"{bn['lockstep_at_most']:.3f} and a CPU ratio of {f2(bn['cpu_at_least'])} with 6 sail processes "
            f"({reach(bn, full)}), and {b1['lockstep_at_most']:.3f} and {f2(b1['cpu_at_least'])} with one ({reach(b1, one)})."
            + cold_room(c, lambda bd: reach(bd, full), lambda bd: reach(bd, one)))


def cold_room(c, reach_full, reach_one):
    # The same compute timed cold (the caches evicted before each call) and the bounds it leaves.
    k, bn, b1 = c.get("cold"), c.get("bound_cold"), c.get("bound_cold_one_process")
    if not k or not bn or not b1:
        return ""
    return (f" Timed cold, with {c['cold_evict_bytes'] >> 10} KiB written before each call as the other processes of a "
            f"tick leave the core's caches, the step took {k['step_us']:.2f} µs, the scoring {k['score_us']:.2f} µs and "
            f"the law {k['law_one_process_us']:.2f} µs in one process, {k['law_per_sail_us']:.2f} µs with a process per "
            f"sail; that compute leaves at best {bn['lockstep_at_most']:.3f} and {f2(bn['cpu_at_least'])} with 6 sail "
            f"processes ({reach_full(bn)}), and {b1['lockstep_at_most']:.3f} and {f2(b1['cpu_at_least'])} with one "
            f"({reach_one(b1)}).")


def against_itself(bb, label):
    # Each layout's floor run twice in each round: how far apart two runs of one loop come here.
    lf = bb.get("library_floor", {})
    parts = []
    for key, who in (("against_itself", "with 6 sail processes"), ("one_process_against_itself", "with one sail process")):
        aa = lf.get(key)
        ls = [x for x in (aa or {}).get("per_round_lockstep", []) if x is not None]
        if not ls:
            continue
        cs = [x for x in aa["per_round_cpu"] if x is not None]
        ps = [x for x in aa.get("per_round_p99_1khz", []) if x is not None]
        spans = [f"the second run's lockstep ticks/s came out at {min(ls):.3f} to {max(ls):.3f} × the first's "
                 f"(median {f2(aa['lockstep'])})"]
        if cs:
            spans.append(f"its CPU per tick {min(cs):.3f} to {max(cs):.3f} × (median {f2(aa['cpu'])})")
        if ps:
            spans.append(f"its 1 kHz round-trip p99 {min(ps):.3f} to {max(ps):.3f} × (median {f2(aa['p99_1khz'])})")
        parts.append(f"{who}, " + ", ".join(spans[:-1]) + (", and " if len(spans) > 1 else "") + spans[-1])
    if not parts:
        return None
    return (f"With {label}, the library floor ran twice in each round, two runs apart: "
            + "; ".join(parts) + ". Two runs of one loop differ by that much on this host, so a per-round ratio "
            "within that spread of its target does not tell on which side of the target the loop is.")


for label, key, _ in benches:
    sentence = against_itself(b[key], spoken(label))
    if sentence:
        reading.append(sentence)
for label, key, _ in benches:
    sentence = compute_room(b[key], spoken(label))
    if sentence:
        reading.append(sentence)
best = max(layouts, key=lambda r: r["realtime_10khz"]["complete_fraction"])
reading.append(
    "Of the four layouts in [Where a tick's time goes](#where-a-ticks-time-goes), the one with the most complete "
    f"10 kHz ticks was {best['layout']}: {pct(best['realtime_10khz']['complete_fraction'])}."
)

# ---- the file ---------------------------------------------------------------
o = []
w = o.append
w("# sailtow benchmarks")
w("")
w(f"Regenerate with `scripts/bench.sh [DURATION_S]` (this file, `docs/img/bench*.svg`, `target/bench/`). "
  f"Measured on {today} with {rustc}, {dur} s per measurement and rate. Every figure in the text below is "
  "written by `scripts/benchmarks-md.py` from that run's JSON. The machine is shared and noisy: compare "
  "figures only within one run, which is why `sailtow bench` interleaves its measurements, each loop next to "
  "the floor it is divided by, and runs every other round in reverse order.")
w("")
w("## The machine")
w("")
w("```text")
w(text("host.txt"))
w("```")
w("")
w("## Targets")
w("")
w("A lockstep, CPU or 1 kHz p99 ratio to the library floor is the median of its rounds' ratios, each of two runs "
  "side by side. It counts as met or not met only when it is farther from its target than the library floor of the "
  "same layout came from itself in the same bench (its second run each round over its first, the median; see "
  "Reading the figures); otherwise it is not resolved. A p99 ratio of the rounds' histograms pooled is shown beside "
  "it: the pooled p99 is the slowest 1 % of all rounds' ticks together, so a round with a long tail in one loop's "
  "run weighs most in it (Reading the figures gives each round's p99 at 1 kHz).")
w("")
w("| target | measured | |")
w("|---|---|---|")
for a, m, v in rows:
    w(f"| {a} | {m} | {v} |")
w("")
w("## What is measured")
w("")
w("- **Round trip**: state published → the last control of the tick seen by the plant, for every tick whose "
  "controls all came (uncensored; a tick with a control that never came is counted as `censored`). A tick is "
  "complete when every control was sent by its deadline (`t_send_ns ≤ deadline_ns`) and seen before the plant "
  "decided the tick (docs/ICD.md, \"Counts\").")
w("- **The library floor** (`sailtow-floor`, `src/floor.rs`) is a minimal loop written directly on iceoryx2: "
  "the same message types and sizes, the same processes (a plant and a process per sail, or with "
  "`--one-process` one for all), and the cheapest wait the library allows (poll(2) on the listener, then "
  "`try_wait`). No sailtow node code is on its path. It is judged like the plant: every tick's round trip, "
  "complete when every control was sent by the deadline.")
w("- **Lockstep per tick**: each round runs every loop for N and for N/10 ticks; CPU (user + system, getrusage "
  "of the loop's processes: the kernel's own accounting of each process, as /proc shows it), context switches "
  "and syscalls (`perf stat -e raw_syscalls:sys_enter` over all the processes) are the difference between "
  "the two runs divided by the extra ticks, which leaves out what a run costs once (start-up, connection, "
  "the final files). Ticks/s is the loop's own rate in the N-tick run. The figures are medians over the "
  "rounds, and each ratio is the median of the rounds' ratios of neighbouring runs. The one-process library "
  "floor runs a second time in each round, two runs from its first: that ratio of a loop to itself is "
  "how far apart two runs come on this machine, against which every other ratio is read.")
w("- The **timer floor** is the bare periodic timerfd's wake-up lateness; the **IPC floor** is sailtow's own "
  "processes with trivial compute (`--trivial`: the plant does not step the dynamics, the sails answer zero "
  "without the law). In lockstep it runs beside the library floor in both layouts, so that the full loop's "
  "ratios split into what sailtow's node code costs against the library and what the dynamics and the law "
  "add (syscalls are not counted for it).")
w("- Every table prints the deadline, the scheduling policy and the process layout it ran with.")
w("")
w("## Reading the figures")
w("")
for r in reading:
    w(r)
    w("")
for label, key, flags in benches:
    w(f"## The loop against its floors: {label}")
    w("")
    w(f"`target/release/sailtow bench --rate-hz 1000,10000 --duration-s {dur} --rounds {b[key]['rounds']} --lockstep-ticks {b[key]['lockstep']['ticks']}"
      + (f" {flags}" if flags else "") + f" --json target/bench/{key}.json --plot docs/img/{key}.svg`")
    w("")
    w("```text")
    w(text(f"{key}.txt"))
    w("```")
    w("")
    w(f"![round trip against its floors, {label}](docs/img/{key}.svg)")
    w("")
if lk:
    def us(layout, hist, pct="p99_us"):
        """One figure of each round's run of a layout (None: the scenario's), in µs, as a list."""
        return ", ".join(f"{(r[layout] if layout else r)[hist][pct]:.0f}" for r in lk["rounds"])

    def judged(v):
        return (f"{v['round_trip_over_floor_p99']:.2f} × the floor on the median of the rounds' ratios "
                f"(goal ≤ {lk['goal_p99_ratio']}: {'met' if v['goal_met'] else 'not met'})")

    w("## Across two hosts")
    w("")
    w(f"`--link` in the default-scheduling bench above: {lk['hosts']}. Each of {len(lk['rounds'])} rounds ran a realtime "
      f"{lk['rate_hz']:g} Hz loop of {lk['ticks']} ticks with its {lk['sails']} sails on the sail host (`sailtow run --remote-sails` "
      f"and `sailtow sails`) and {lk['ticks']} bare Zenoh ping-pongs between the same hosts (one state-sized ping, "
      f"{lk['sails']} control-sized pongs), the order turned each round. The link's round trip (T4 − T1 at the plant host's "
      f"bridge) had p99s of {us(None, 'round_trip')} µs, bare Zenoh {us(None, 'floor_round_trip')} µs: "
      f"{lk['round_trip_over_floor_p99']:.2f} × on the median of the rounds' ratios (goal ≤ {lk['goal_p99_ratio']}: "
      f"{'met' if lk['goal_met'] else 'not met'}). The link delay δ, the round trip less the time the sail host held the "
      f"exchange (its sails' compute and its bridge), had p99s of {us(None, 'link_delay')} µs: "
      f"{lk['delay_over_floor_p99']:.2f} × the floor.")
    one = lk.get("one_process")
    if one:
        w("")
        w(f"Each round also ran the same loop with one sail process playing all {lk['sails']} sails on the sail host "
          f"(`--set loop.sail_processes=one` on both halves; it and the in-bridge run below ran between the loop and the floor, "
          f"in an order mirrored each round): "
          f"the floor's pongs come from one process too. Its round trip had p99s of {us('one_process', 'round_trip')} µs: "
          f"{judged(one)}, and its δ p99s of {us('one_process', 'link_delay')} µs: {one['delay_over_floor_p99']:.2f} ×.")
    ib = lk.get("in_bridge")
    if ib:
        w("")
        w(f"And each round ran it with every sail answered inside the sail host's bridge (`sailtow sails --in-bridge`: the "
          f"sail processes' own answering code and law, called from Zenoh's callback, each control put onto the link as it "
          f"is computed; no sail process and no iceoryx2 on the sail host), as the floor's pongs are answered from the "
          f"callback. Its round trip had p50s of {us('in_bridge', 'round_trip', 'p50_us')} µs and p99s of "
          f"{us('in_bridge', 'round_trip')} µs: {judged(ib)}, and its δ p99s "
          f"of {us('in_bridge', 'link_delay')} µs: {ib['delay_over_floor_p99']:.2f} ×.")
    w("")
w("## Where a tick's time goes")
w("")
w("`scripts/where-time-goes.py target/release/sailtow target/bench/layouts 30000 30000`: the default scenario in "
  "lockstep (30,000 ticks) and at 10 kHz (30,000 ticks, default scheduling), in four process layouts. CPU and "
  "context switches are those of all the run's processes per tick, from getrusage(RUSAGE_CHILDREN), start-up "
  "and final writes included.")
w("")
w(text("layouts.md"))
w("")
w("## In-process simulation")
w("")
runs = ", ".join(f"{x:.3e}" for x in sim["runs"])
w(f"`target/release/sailtow sim` (the 2-day loose example, full dynamics, RK4, 6 sails, one core, writing its "
  f"trajectory, events and plots): {sim['sail_steps_per_s']:.3e} sail-steps/s, the median of 5 runs of "
  f"{sim['sail_steps']} sail-steps (all: {runs}).")
w("")
w("## Zero allocation")
w("")
w("`cargo test --release --test alloc -- --nocapture`: a counting global allocator around the plant's and a "
  "sail's loops (threads of one process over real iceoryx2 shared memory), counting over the steady-state "
  "ticks it names.")
w("")
w("```text")
w(alloc)
w("```")
w("")
w("## Criterion benches of the pure core")
w("")
w("`cargo bench --bench core` (median with the 95 % interval):")
w("")
w("```text")
w(crit)
w("```")
print("\n".join(o))
