#!/usr/bin/env python3
"""What a long soak showed, from its run folder(s): a Markdown table that
README's "One hour of the main job" is generated from.

    python3 scripts/soak-report.py DIR [DIR ...]

Every figure comes from the folder's soak.json, summary.json, intervals.csv,
trajectory.csv and procs.csv; nothing is typed in by hand."""
import csv
import json
import sys
from pathlib import Path


def run(d: Path):
    soak = json.loads((d / "soak.json").read_text())
    summ = json.loads((d / "summary.json").read_text())
    m = soak["measured"]
    sc = summ["scenario"]
    every = round(sc["run"]["output_every_s"] / sc["dynamics"]["dt_s"])
    n = sc["sail"]["count"]
    ticks = summ["counts"]["ticks"]
    traj_rows = sum(1 for _ in open(d / "trajectory.csv")) - 1
    traj_want = (ticks // every + 1) * n
    rows = list(csv.DictReader(open(d / "intervals.csv")))
    interval_ticks = sum(int(r["interval_ticks"]) for r in rows)
    procs = soak["processes"]
    growth = {p["process"]: p["rss_growth_kb"] for p in procs}
    peak = {p["process"]: p["peak_rss_kb"] for p in procs}
    pol = sorted({p.get("policy", "?") for p in (summ.get("realtime_settings") or {}).get("processes", [])})
    return {
        "folder": str(d),
        "policy": ", ".join(pol) or "?",
        "verdict": soak["verdict"],
        "ended_by": summ.get("ended_by", "?"),
        "ticks": f"{ticks} of {soak['ticks_planned']}",
        "trajectory rows": f"{traj_rows} of {traj_want}",
        "intervals.csv": f"{len(rows)} rows to t = {float(rows[-1]['t_s']):.1f} s, {interval_ticks} ticks in all",
        "miss rate": f"{100 * m['miss_rate']:.4f} %",
        "incomplete / missed / late": f"{m['incomplete']} / {m['missed']} / {m['late']}",
        "round trip p50 / p99 / p99.9 / max [µs]": " / ".join(
            f"{m[k]:.1f}" for k in ("round_trip_p50_us", "round_trip_p99_us", "round_trip_p999_us", "round_trip_max_us")
        ),
        "worst interval p99 [µs]": f"{m['worst_interval_p99_us']:.1f}",
        "RSS growth, first to last sample [kB]": ", ".join(f"{k} {v:+d}" for k, v in growth.items()),
        "peak RSS [kB]": ", ".join(f"{k} {v}" for k, v in peak.items()),
        "lost wake-ups / stalls": f"{summ['counts'].get('lost_wakeups', 0)} / {summ['counts'].get('stalls', 0)}",
        "host": f"{summ['host']['kernel']}, {summ['host']['cpus']} CPUs",
        "load average (1 min) while it ran, min / median / max": load(d, soak["elapsed_s"]),
    }


def load(d: Path, elapsed_s: float):
    # scripts/soak-1h.sh writes DIR.load.csv: unix time, 1, 5, 15 min loads,
    # a row a minute from the start; rows after the soak's end do not count.
    p = Path(str(d) + ".load.csv")
    if not p.exists():
        return "not sampled"
    rows = [r for r in csv.reader(open(p)) if len(r) == 4][: int(elapsed_s // 60)]
    v = sorted(float(r[1]) for r in rows)
    if not v:
        return "not sampled"
    return f"{v[0]:.2f} / {v[len(v) // 2]:.2f} / {v[-1]:.2f} ({len(v)} samples)"


def main(argv):
    if len(argv) < 2:
        sys.exit(__doc__)
    runs = [run(Path(a)) for a in argv[1:]]
    keys = list(runs[0].keys())
    print("| | " + " | ".join(r["policy"] for r in runs) + " |")
    print("|---|" + "---|" * len(runs))
    for k in keys:
        if k == "policy":
            continue
        print(f"| {k} | " + " | ".join(str(r[k]) for r in runs) + " |")


if __name__ == "__main__":
    main(sys.argv)
