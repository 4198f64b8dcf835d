#!/usr/bin/env bash
# Regenerates BENCHMARKS.md: the machine, the exact commands, the results.
# Usage: scripts/bench.sh [DURATION_S]   (default 20 s per measurement and rate)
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
"$bin" sim --quiet --out "$out/sim" > /dev/null
sim_speed=$(python3 -c "import json;d=json.load(open('$out/sim/summary.json'));print(f\"{d['sail_steps_per_s']:.3e} sail-steps/s ({d['sail_steps']} sail-steps in {d['wall_s']:.2f} s)\")")
cargo bench --bench core 2>/dev/null | grep -E "time:|^[a-z_]+/" | paste - - 2>/dev/null > "$out/criterion.txt" || true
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
  echo "## In-process simulation"
  echo
  echo "\`target/release/sailtow sim\` (the 2-day loose example, full dynamics, RK4, 6 sails, one core): $sim_speed"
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
