#!/usr/bin/env bash
# The one-hour soak of the main job (issue 16), not in CI: the default
# scenario (six sails, 1 kHz, realtime) for DURATION under SCHED_OTHER or
# SCHED_FIFO, a report a minute, then scripts/soak-report.py on its folder.
#
#   scripts/soak-1h.sh other|fifo [DURATION (1h)] [OUT (target/soak-1h/POLICY)]
#
# Exits with the soak's status (0 pass, 1 a process failed, 130 interrupted;
# no thresholds are given, so 3/4/5 cannot happen).
set -euo pipefail
cd "$(dirname "$0")/.."
policy=${1:?usage: scripts/soak-1h.sh other|fifo [DURATION] [OUT]}
dur=${2:-1h}
out=${3:-target/soak-1h/$policy}
case "$policy" in
  other) rt=() ;;
  fifo) rt=(--rt-priority 50) ;;
  *) echo "scripts/soak-1h.sh: policy must be other or fifo, got '$policy'" >&2; exit 2 ;;
esac
cargo build --locked --release --quiet
rm -rf "$out" "$out.bin" "$out.load.csv"
# A copy of the binary, so that a rebuild during the hour cannot touch the
# processes it starts (a restarted sail included).
mkdir -p "$out.bin"
cp target/release/sailtow "$out.bin/sailtow"
# What else the machine ran meanwhile: /proc/loadavg once a minute.
(while sleep 60; do echo "$(date +%s),$(cut -d' ' -f1-3 /proc/loadavg | tr ' ' ',')"; done) > "$out.load.csv" &
sampler=$!
set +e
"$out.bin/sailtow" soak --duration "$dur" --report-every 60s --out "$out" "${rt[@]}"
code=$?
set -e
kill "$sampler" 2>/dev/null || true
python3 scripts/soak-report.py "$out"
exit "$code"
