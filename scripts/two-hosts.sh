#!/usr/bin/env bash
# Two hosts on one machine (root): the plant in one network namespace, the
# sails in another, joined by a veth pair (169.254.77.1 and .2), each with a
# private /dev/shm and /tmp/iceoryx2 so nothing passes through shared memory.
# Runs README's two-machine walkthrough there and writes, from the run's
# summary.json, the README block (readme-block.md in the run folder).
#
#   scripts/two-hosts.sh [OUT_DIR] [KEY=VALUE ...]        one run (the README block)
#   scripts/two-hosts.sh floor OUT_DIR [ROUNDS] [TICKS]   the link against its floor:
#     ROUNDS x (a realtime 1 kHz run of TICKS ticks with a process per sail on
#     the sail host, the same with the sails in its bridge (sailtow sails
#     --in-bridge), then TICKS bare Zenoh ping-pongs with the same payloads
#     between the same two hosts), interleaved;
#     OUT_DIR/link-floor.md is the table, from the runs' JSON.
# The tables are written by scripts/two-hosts-report.py.
#
# Needs target/release/sailtow and target/release/sailtow-bridge:
#   cargo build --release && cargo build --release -p sailtow-bridge
set -euo pipefail
cd "$(dirname "$0")/.."
mode=run
if [ "${1:-}" = floor ]; then mode=floor; shift; fi
out=${1:-runs/two-hosts-$(date +%s)}
shift || true
if [ $mode = floor ]; then rounds=${1:-5}; ticks=${2:-10000}; sets=("loop.ticks=$ticks"); else sets=("$@"); fi
[ "$(id -u)" = 0 ] || { echo "error: network namespaces need root" >&2; exit 2; }
bin=target/release
for b in sailtow sailtow-bridge; do
  [ -x "$bin/$b" ] || { echo "error: $bin/$b is missing: cargo build --release && cargo build --release -p sailtow-bridge" >&2; exit 2; }
done
p=sailtow-demo-$$-plant s=sailtow-demo-$$-sail
cleanup() { ip netns del "$p" 2>/dev/null || true; ip netns del "$s" 2>/dev/null || true; }
trap cleanup EXIT
ip netns add "$p"; ip netns add "$s"
ip link add veth-plant netns "$p" type veth peer name veth-sail netns "$s"
ip -n "$p" addr add 169.254.77.1/30 dev veth-plant; ip -n "$s" addr add 169.254.77.2/30 dev veth-sail
for n in "$p" "$s"; do ip -n "$n" link set lo up; done
ip -n "$p" link set veth-plant up; ip -n "$s" link set veth-sail up
host() { # host NS CMD...: the command in that namespace with its own /dev/shm and /tmp/iceoryx2
  local ns=$1; shift
  ip netns exec "$ns" unshare -m --propagation private sh -c \
    'mount -t tmpfs shm /dev/shm && mkdir -p /tmp/iceoryx2 && mount -t tmpfs iox2 /tmp/iceoryx2 && exec "$@"' sh "$@"
}
setargs=()
for kv in "${sets[@]}"; do setargs+=(--set "$kv"); done
one_run() { # one_run DIR [SAILS_FLAG ...]: the walkthrough, both halves, into DIR
  local d=$1 id=two-hosts-$$-$RANDOM
  shift
  mkdir -p "$(dirname "$d")"
  host "$p" "$bin/sailtow" run "${setargs[@]}" --remote-sails 0,1,2,3,4,5 --listen tcp/169.254.77.1:7447 \
    --run-id "$id" --out "$d" --quiet > "$d.plant.txt" 2> "$d.plant.err" &
  local plant=$!
  sleep 0.5
  host "$s" "$bin/sailtow" sails "${setargs[@]}" "$@" --connect tcp/169.254.77.1:7447 --run-id "$id" > "$d.sails.txt" 2> "$d.sails.err"
  wait "$plant"
  mv "$d.plant.txt" "$d.plant.err" "$d.sails.txt" "$d.sails.err" "$d/"
}
if [ $mode = floor ]; then
  mkdir -p "$out"
  for r in $(seq 1 "$rounds"); do
    one_run "$out/loop-$r"
    one_run "$out/bridge-$r" --in-bridge
    # exec: $! is then the bridge itself, which the kill below ends.
    (exec ip netns exec "$p" "$bin/sailtow-bridge" floor-pong --listen tcp/169.254.77.1:7448) &
    pong=$!
    host "$s" "$bin/sailtow-bridge" floor-ping --connect tcp/169.254.77.1:7448 --count "$ticks" > "$out/floor-$r.json"
    kill -TERM "$pong" 2>/dev/null || true
    wait "$pong" || true
  done
  python3 scripts/two-hosts-report.py floor "$out" "$rounds" "$ticks"
else
  one_run "$out"
  python3 scripts/two-hosts-report.py run "$out" "${sets[*]:-}"
fi
