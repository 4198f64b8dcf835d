#!/usr/bin/env bash
# Regenerates every run output README.md shows, between its markers, with
# the sentences about them generated from each run's JSON:
#   readme-run     the main job (`sailtow run`, embedded default scenario);
#                  docs/img/latency.svg comes from it
#   readme-one     10 kHz with one controller process on one CPU
#   readme-soak    a soak with thresholds, then the same with RT flags
#   readme-replay  a realtime run with injected faults, and its replay
# Usage: scripts/readme-run.sh [SOAK_DURATION]   (default 1m)
set -euo pipefail
cd "$(dirname "$0")/.."
soak="${1:-1m}"
cargo build --release --bins
bin=target/release/sailtow
out=target/readme
rm -rf "$out"
mkdir -p "$out"
cut -d' ' -f1 /proc/loadavg > "$out/loadavg"
"$bin" run --run-id readme --out "$out/run" > "$out/run.txt"
cp "$out/run/latency.svg" docs/img/latency.svg
one=(--set loop.sail_processes=one --set loop.rate_hz=10000 --set run.duration_s=50000 --cpu-affinity 1)
"$bin" run --run-id readme-one "${one[@]}" --out "$out/one" > "$out/one.txt"
soak_args=(--duration "$soak" --report-every 15s --max-miss-rate 0.01 --max-p99-us 500)
{ echo "\$ sailtow soak ${soak_args[*]} --out $out/soak"; "$bin" soak "${soak_args[@]}" --out "$out/soak" 2>&1 || echo "\$ echo \$?"$'\n'"$?"; } > "$out/soak.txt"
"$bin" soak "${soak_args[@]}" --rt-priority 10 --mlockall --quiet --out "$out/soak-rt" > /dev/null 2>&1 || true
inj=(--set sail.count=3 --set loop.ticks=3000 --set noise.position_sigma_m=0.5 --set faults.delay=lognormal
  --set faults.delay_us=150 --set faults.delay_log_sigma=1 --set 'faults.delay_sails=[1]'
  --set faults.clock_jitter_us=100 --set 'faults.crash_sails=[2]' --set faults.crash_at_tick=1000)
{ "$bin" run --run-id readme-inj "${inj[@]}" --out "$out/inj"; "$bin" replay "$out/inj" --quiet --out "$out/replay"; } > "$out/replay.txt"
python3 - "$out" "${one[*]}" "${inj[*]}" <<'PYEOF'
import datetime, json, re, sys
out, one_args, inj_args = sys.argv[1:4]
load = lambda p: json.load(open(f"{out}/{p}"))
printed = lambda p: open(f"{out}/{p}").read().rstrip("\n")
block = lambda text: f"```text\n{text}\n```"
s = load("run/summary.json")
c, h, b = s["counts"], s["host"], s.get("baseline", {})
late, lost = sum(c["late_per_sail"]), sum(c["lost_per_sail"])
machine = f"this {h['cpus']}-core machine ({datetime.date.today()}, kernel {h['kernel']})"
blocks = {}
blocks["readme-run"] = f"""On {machine}, {h['sched_policy']}, with a 1-minute load average of
{open(f"{out}/loadavg").read().strip()} just before it (/proc/loadavg), `scripts/readme-run.sh` printed:

{block(printed('run.txt'))}

Generated from that run's summary.json: {c['complete']} of {c['ticks']} ticks were complete; {late}
controls were late, of which {c['stale']} came later (stale) and {lost} never ({c['censored']} censored
ticks); the plant's timer skipped {c['missed']} periods. Against the injection-free lockstep baseline
those late controls moved the smallest separation by {b.get('min_pair_distance_m', {}).get('delta', float('nan')):+.3e} m and the largest tracking error
by {b.get('max_target_error_m', {}).get('delta', float('nan')):+.3e} m. The round trip's p99 is {s['round_trip']['p99_us']:.1f} µs over every tick whose
controls all came, {s['round_trip_complete']['p99_us']:.1f} µs over the complete ticks alone."""
o = load("one/summary.json")
blocks["readme-one"] = f"""`sailtow run {one_args}` on {machine}
({100 * o['counts']['complete'] / o['counts']['ticks']:.2f} % of the ticks complete, from its summary.json):

{block(printed('one.txt'))}"""
k, r = load("soak/soak.json"), load("soak-rt/soak.json")
m, mr = k["measured"], r["measured"]
blocks["readme-soak"] = f"""A {k['duration_s']:.0f} s soak of the default scenario (six sails, 1 kHz) on {machine}; the
progress lines go to standard error, one per report because it was not a terminal:

{block(printed('soak.txt'))}

Generated from its soak.json: the verdict is `{k['verdict']}` (exit status {k['exit_code']}), miss rate
{100 * m['miss_rate']:.4f} % against the {100 * k['thresholds']['max_miss_rate']:.2f} % asked for, round-trip p99 {m['round_trip_p99_us']:.1f} µs against
{k['thresholds']['max_p99_us']:.0f} µs. The same soak right after with `--rt-priority 10 --mlockall`: `{r['verdict']}`, miss rate
{100 * mr['miss_rate']:.4f} %, round-trip p99 {mr['round_trip_p99_us']:.1f} µs."""
i, p = load("inj/summary.json"), load("replay/summary.json")
blocks["readme-replay"] = f"""`sailtow run {inj_args}`, then `sailtow replay <that run> --quiet` (on
{machine}; the replay's trajectory hash {p['trajectory_hash']} against the recording's {i['trajectory_hash']}):

{block(printed('replay.txt'))}"""
text = open("README.md").read()
for name, body in blocks.items():
    assert f"<!-- {name}:begin -->" in text and f"<!-- {name}:end -->" in text, f"README.md has no {name} markers"
    text = re.sub(rf"(<!-- {name}:begin -->\n).*?(<!-- {name}:end -->)", lambda mm: mm.group(1) + body + "\n" + mm.group(2), text, flags=re.S)
open("README.md", "w").write(text)
PYEOF
echo "README.md and docs/img/latency.svg regenerated from $out"
