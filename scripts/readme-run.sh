#!/usr/bin/env bash
# Regenerates README's "What the main job prints": runs the main job
# (`sailtow run` on the embedded default scenario, run id "readme"), puts
# what it printed between the readme-run markers of README.md with a
# paragraph generated from the run's summary.json, and copies its latency
# plot to docs/img/latency.svg.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --bins
out=target/readme-run
rm -rf "$out"
target/release/sailtow run --run-id readme --out "$out" > "$out.txt"
cp "$out/latency.svg" docs/img/latency.svg
python3 - "$out" "$out.txt" <<'PYEOF'
import json, re, sys, datetime
out, printed = sys.argv[1], open(sys.argv[2]).read().rstrip("\n")
s = json.load(open(f"{out}/summary.json"))
c, h, b = s["counts"], s["host"], s.get("baseline", {})
late, lost = sum(c["late_per_sail"]), sum(c["lost_per_sail"])
d_pair = b.get("min_pair_distance_m", {}).get("delta", float("nan"))
d_track = b.get("max_target_error_m", {}).get("delta", float("nan"))
text = f"""On this {h['cpus']}-core machine ({datetime.date.today()}, kernel {h['kernel']}, {h['sched_policy']}, nothing else
running), `scripts/readme-run.sh` printed:

```text
{printed}
```

Generated from that run's summary.json: {c['complete']} of {c['ticks']} ticks were complete; {late}
controls were late, of which {c['stale']} came later (stale) and {lost} never ({c['censored']} censored
ticks); the plant's timer skipped {c['missed']} periods. Against the injection-free lockstep baseline
those late controls moved the smallest separation by {d_pair:+.3e} m and the largest tracking error
by {d_track:+.3e} m. The round trip's p99 is {s['round_trip']['p99_us']:.1f} µs over every tick whose
controls all came, {s['round_trip_complete']['p99_us']:.1f} µs over the complete ticks alone."""
r = open("README.md").read()
assert "<!-- readme-run:begin -->" in r and "<!-- readme-run:end -->" in r, "README.md has no readme-run markers"
new = re.sub(r"(<!-- readme-run:begin -->\n).*?(<!-- readme-run:end -->)", lambda m: m.group(1) + text + "\n" + m.group(2), r, flags=re.S)
open("README.md", "w").write(new)
PYEOF
echo "README.md and docs/img/latency.svg regenerated from $out"
