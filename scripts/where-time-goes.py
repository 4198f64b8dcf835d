#!/usr/bin/env python3
"""Where a tick's time goes: the loop in a few process layouts, with the CPU
the processes used (user and system, from getrusage of the children) and
their context switches, per tick. Used by scripts/bench.sh; prints a
Markdown table and writes the figures as JSON.

Usage: where-time-goes.py SAILTOW OUT_DIR [LOCKSTEP_TICKS] [RT_TICKS]
"""
import json
import resource
import subprocess
import sys

exe, out = sys.argv[1], sys.argv[2]
lockstep_ticks = int(sys.argv[3]) if len(sys.argv) > 3 else 30000
rt_ticks = int(sys.argv[4]) if len(sys.argv) > 4 else 30000

# (label, loop.sail_processes, extra flags); 6 sails each
layouts = [
    ("a process per sail (7 processes), any CPU", "per_sail", []),
    ("a process per sail (7 processes), all on CPU 1", "per_sail", ["--cpu-affinity", "1"]),
    ("one process for the 6 sails (2 processes), any CPU", "one", []),
    ("one process for the 6 sails (2 processes), both on CPU 1", "one", ["--cpu-affinity", "1"]),
]


def measure(name, processes, flags, sets):
    folder = f"{out}/{name}"
    args = [exe, "run", "--quiet", "--out", folder, "--set", f"loop.sail_processes={processes}"] + flags
    for s in sets:
        args += ["--set", s]
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run(args, check=True, stdout=subprocess.DEVNULL)
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    d = json.load(open(f"{folder}/summary.json"))
    t = d["ticks_planned"]
    return {
        "ticks": t,
        "ticks_per_s": d["achieved_rate_hz"],
        "complete_fraction": d["counts"]["complete"] / t,
        "round_trip_p99_us": d["round_trip"]["p99_us"],
        "user_us_per_tick": (r1.ru_utime - r0.ru_utime) / t * 1e6,
        "system_us_per_tick": (r1.ru_stime - r0.ru_stime) / t * 1e6,
        "voluntary_switches_per_tick": (r1.ru_nvcsw - r0.ru_nvcsw) / t,
        "involuntary_switches_per_tick": (r1.ru_nivcsw - r0.ru_nivcsw) / t,
    }


rows = []
for k, (label, processes, flags) in enumerate(layouts):
    ls = measure(f"lockstep-{k}", processes, flags, ["loop.mode=lockstep", f"loop.ticks={lockstep_ticks}", f"run.duration_s={lockstep_ticks}"])
    rt = measure(
        f"rt10k-{k}",
        processes,
        flags,
        ["loop.mode=realtime", "loop.rate_hz=10000", f"loop.ticks={rt_ticks}", f"run.duration_s={rt_ticks}"],
    )
    rows.append({"layout": label, "sail_processes": processes, "flags": flags, "lockstep": ls, "realtime_10khz": rt})
json.dump(rows, open(f"{out}/where-time-goes.json", "w"), indent=1)

print("| layout | lockstep ticks/s | CPU per lockstep tick: user + system [µs] | context switches per tick (voluntary + involuntary) | 10 kHz complete in time | 10 kHz round-trip p99 [µs] |")
print("|---|---|---|---|---|---|")
for r in rows:
    ls, rt = r["lockstep"], r["realtime_10khz"]
    print(
        f"| {r['layout']} | {ls['ticks_per_s']:.0f} | {ls['user_us_per_tick']:.1f} + {ls['system_us_per_tick']:.1f} "
        f"| {ls['voluntary_switches_per_tick']:.2f} + {ls['involuntary_switches_per_tick']:.2f} "
        f"| {100 * rt['complete_fraction']:.2f} % | {rt['round_trip_p99_us']:.1f} |"
    )
