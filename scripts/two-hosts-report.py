"""The tables of scripts/two-hosts.sh, written from the runs' JSON.

  two-hosts-report.py run DIR "SETS"          -> DIR/readme-block.md
  two-hosts-report.py floor DIR ROUNDS TICKS  -> DIR/link-floor.md, link-floor.json
"""
import json
import statistics
import sys


def pct(h):
    return f"{h['p50_us']:.0f} / {h['p99_us']:.0f} / {h['max_us']:.0f}"


def run(d, sets):
    s = json.load(open(f"{d}/summary.json"))
    l, c, o = s["link"], s["counts"], s["link"]["offset"]
    rows = [
        ("round trip on the link (T4 − T1, exact)", pct(l["round_trip"])),
        ("link delay δ (the round trip less the sail host's hold)", pct(l["link_delay"])),
        ("one way, plant → sails (corrected)", pct(l["one_way_out"])),
        ("one way, sails → plant (corrected)", pct(l["one_way_back"])),
        ("the plant's round trip (publish → every control seen)", pct(s["round_trip"])),
    ]
    t = [f"From `scripts/two-hosts.sh {d}{(' ' + sets) if sets else ''}` (summary.json of run `{s['run_id']}`, "
         f"{c['ticks']} ticks, {s['scenario']['loop']['mode']} at {s['scenario']['loop']['rate_hz']:g} Hz):", "",
         "| figure | p50 / p99 / max [µs] |", "|---|---|"]
    t += [f"| {a} | {b} |" for a, b in rows]
    lp = s["scenario"]["loop"]
    deadline_us = lp["deadline_fraction"] * 1e6 / lp["rate_hz"]
    over = s["round_trip"]["p50_us"] > deadline_us
    t += ["",
          f"The deadline is {deadline_us:.0f} µs after each tick's slot (`loop.deadline_fraction = {lp['deadline_fraction']:g}` "
          f"at {lp['rate_hz']:g} Hz); the plant's round trip across the link (the last row) had a median of "
          f"{s['round_trip']['p50_us']:.0f} µs, " + ("longer than that, so most ticks miss it: a remote sail on this machine "
          "needs a longer period or deadline." if over else "within it.") + " "
          f"Clock offset (sail − plant): {o['offset_ns'] / 1e3:.1f} ± {o['offset_uncertainty_ns'] / 1e3:.1f} µs over "
          f"{o['windows']} windows of {o['window_s']:g} s (drift {o['drift_ppm']:.2f} ppm); the true offset is 0 (one "
          f"machine's clock). One-way figures {'trusted' if l['one_way_trusted'] else 'not trusted'}: {l['one_way_why']}. "
          f"Ticks complete: {c['complete']} of {c['ticks']}; controls relayed: {l['controls_relayed']}."]
    open(f"{d}/readme-block.md", "w").write("\n".join(t) + "\n")
    print("\n".join(t))


def floor(d, rounds, ticks):
    rows, ratios = [], {"loop": ([], []), "bridge": ([], [])}
    who = {"loop": "a process per sail", "bridge": "in its bridge (`--in-bridge`)"}
    for r in range(1, rounds + 1):
        f = json.load(open(f"{d}/floor-{r}.json"))["round_trip"]
        fl = f["p99_us"]
        for kind in ("loop", "bridge"):
            l = json.load(open(f"{d}/{kind}-{r}/summary.json"))["link"]
            rt, de = l["round_trip"]["p99_us"], l["link_delay"]["p99_us"]
            ratios[kind][0].append(rt / fl)
            ratios[kind][1].append(de / fl)
            rows.append(f"| {r} | {who[kind]} | {l['round_trip']['p50_us']:.0f} / {rt:.0f} "
                        f"| {l['link_delay']['p50_us']:.0f} / {de:.0f} | {f['p50_us']:.0f} / {fl:.0f} | {rt / fl:.2f} "
                        f"| {de / fl:.2f} |")
    t = [f"From `scripts/two-hosts.sh floor {d} {rounds} {ticks}`: per round, a realtime 1 kHz run of {ticks} ticks with "
         "six remote sails played by a process each on the sail host, the same with the six answered inside the sail "
         f"host's bridge (`sailtow sails --in-bridge`), then {ticks} bare Zenoh ping-pongs at 1 kHz (1616 B out; the sixth "
         "104 B reply ends one) between the same two hosts.", "",
         "| round | the sails on the sail host | link round trip T4 − T1, p50 / p99 [µs] | link delay δ, p50 / p99 [µs] "
         "| bare Zenoh, p50 / p99 [µs] | round trip p99 ÷ floor p99 | δ p99 ÷ floor p99 |",
         "|---|---|---|---|---|---|---|"] + rows
    said = {"loop": "with a process per sail", "bridge": "with the sails in the bridge (`--in-bridge`)"}
    t += [""] + [f"Median over the rounds {said[k]}: round trip p99 ÷ floor p99 = "
                 f"{statistics.median(ratios[k][0]):.2f}; δ p99 ÷ floor p99 = {statistics.median(ratios[k][1]):.2f} "
                 "(the goal: within 1.2)." for k in ("loop", "bridge")]
    open(f"{d}/link-floor.md", "w").write("\n".join(t) + "\n")
    json.dump({k: {"round_trip_over_floor_p99": v[0], "delay_over_floor_p99": v[1]} for k, v in ratios.items()},
              open(f"{d}/link-floor.json", "w"), indent=1)
    print("\n".join(t))


if __name__ == "__main__":
    if sys.argv[1] == "floor":
        floor(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]))
    else:
        run(sys.argv[2], sys.argv[3] if len(sys.argv) > 3 else "")
