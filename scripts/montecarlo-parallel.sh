#!/usr/bin/env bash
# Monte Carlo across machines with GNU parallel over ssh: shard K of N
# (`sailtow montecarlo --shard K/N`) runs on one of HOSTS in a scratch folder
# of its own, its folder comes back as OUT/shard-K (--return), then this
# machine merges the N folders into OUT/merged: the same table,
# montecarlo.csv, summary.json and plots as one run of every seed.
#
#   scripts/montecarlo-parallel.sh HOSTS OUT N SCENARIO [sailtow montecarlo flags…]
#
# HOSTS: parallel's --sshlogin list, e.g. "node1,alice@node2,2/node3,:"
#   (2/node3: two shards at a time there; ":" is this machine, whose shards
#   run in OUT itself). A shard uses every CPU of its host (montecarlo's
#   default --jobs).
# SCENARIO: a scenario file, copied into each shard's folder and sent with
#   it (--transferfile OUT/shard-K/scenario.toml, so shards that share a
#   host never share it), or "-" for the embedded default.
# e.g.
#   scripts/montecarlo-parallel.sh node1,node2,: runs/mc-loose 12 config/loose.toml \
#       --seeds 1200 --case-timeout-s 600 --retries 1
#
# Every host needs sailtow of one version (the merge refuses another) on its
# PATH, or at SAILTOW (the same path on every host). Do not pass --shard or
# --out. Exits with the merge's status (2 names a shard that is missing).
set -euo pipefail
sailtow=${SAILTOW:-sailtow}
if (($# < 4)); then
  echo "usage: scripts/montecarlo-parallel.sh HOSTS OUT N SCENARIO|- [sailtow montecarlo flags…]" >&2
  exit 2
fi
hosts=$1 out=$2 n=$3 scenario=$4
shift 4
if ! [[ $n =~ ^[1-9][0-9]{0,5}$ ]]; then
  echo "scripts/montecarlo-parallel.sh: N must be a whole number of shards from 1 to --seeds, got '$n'" >&2
  exit 2
fi
mkdir -p "$out"
scen=() transfer=()
if [[ $scenario != - ]]; then
  for ((k = 1; k <= n; k++)); do
    mkdir -p "$out/shard-$k"
    cp -- "$scenario" "$out/shard-$k/scenario.toml"
  done
  scen=('shard-{}/scenario.toml')
  transfer=(--transferfile 'shard-{}/scenario.toml')
fi
cd "$out"
# Bad flags or a bad scenario are refused here once (exit 2), not on N hosts.
"$sailtow" montecarlo "${scen[@]//\{\}/1}" "$@" --shard "1/$n" --dry-run --out .check >/dev/null
rm -rf .check
# --quote keeps each argument one word on the remote shell; {} is K.
parallel --sshlogin "$hosts" --jobs 1 --workdir . "${transfer[@]}" --return 'shard-{}' --cleanup \
  --joblog parallel.log --halt never --tag --quote \
  "$sailtow" montecarlo "${scen[@]}" "$@" --shard '{}'/"$n" --out 'shard-{}' \
  ::: $(seq 1 "$n") || echo "scripts/montecarlo-parallel.sh: some shards failed (parallel.log); merging what came back" >&2
dirs=()
for ((k = 1; k <= n; k++)); do dirs+=("shard-$k"); done
exec "$sailtow" montecarlo merge "${dirs[@]}" --out merged
