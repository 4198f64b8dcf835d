#!/usr/bin/env bash
# Monte Carlo across a Slurm cluster: a job array of N tasks, task K running
# shard K of N (`sailtow montecarlo --shard K/N`, Slurm's array index counts
# from 1 as --shard does) into OUT/shard-K, then a merge job that starts
# once every task has ended (afterany: a task that failed is then named by
# the merge, exit 2, instead of the merge never running) and writes what one
# run of every seed writes into OUT/merged.
#
#   scripts/montecarlo-slurm.sh OUT N [SCENARIO] [sailtow montecarlo flags…]
#
# e.g. (on the login node)
#   scripts/montecarlo-slurm.sh /scratch/$USER/mc-loose 16 "$PWD/config/loose.toml" \
#       --seeds 10000 --case-timeout-s 600 --retries 1
#
# OUT and the scenario file must be on a file system every node sees (give
# the scenario's absolute path). SAILTOW names the executable (default:
# sailtow on PATH), the same version on every node (the merge refuses
# another). CPUS sets each task's --cpus-per-task and montecarlo --jobs
# (default 1); sbatch's own variables set the rest (SBATCH_PARTITION,
# SBATCH_ACCOUNT, SBATCH_TIMELIMIT, …). Do not pass --shard or --out.
set -euo pipefail
sailtow=${SAILTOW:-sailtow}

shard_dirs() { # OUT N → OUT/shard-1 … OUT/shard-N, by name, so a missing one is named
  local k
  for ((k = 1; k <= $2; k++)); do printf '%s\n' "$1/shard-$k"; done
}

if [[ -n ${SAILTOW_MC_MERGE:-} ]]; then
  # The merge job.
  mapfile -t dirs < <(shard_dirs "$1" "$2")
  exec "$sailtow" montecarlo merge "${dirs[@]}" --out "$1/merged"
fi

if [[ -n ${SLURM_ARRAY_TASK_ID:-} ]]; then
  # A task of the array.
  out=$1 n=$2
  shift 2
  jobs=(--jobs "${SLURM_CPUS_PER_TASK:-1}")
  for a in "$@"; do [[ $a == --loop ]] && jobs=(); done # the loop runs one case at a time
  exec "$sailtow" montecarlo "$@" "${jobs[@]}" --shard "$SLURM_ARRAY_TASK_ID/$n" --out "$out/shard-$SLURM_ARRAY_TASK_ID"
fi

# On the login node: check, then submit.
if (($# < 2)); then
  echo "usage: scripts/montecarlo-slurm.sh OUT N [SCENARIO] [sailtow montecarlo flags…]" >&2
  exit 2
fi
out=$1 n=$2
shift 2
if ! [[ $n =~ ^[1-9][0-9]{0,5}$ ]]; then
  echo "scripts/montecarlo-slurm.sh: N must be a whole number of shards from 1 to --seeds, got '$n'" >&2
  exit 2
fi
mkdir -p "$out"
out=$(cd "$out" && pwd)
# Bad flags or a bad scenario are refused here once (exit 2), not in N tasks.
"$sailtow" montecarlo "$@" --shard "1/$n" --dry-run --out "$out/.check" >/dev/null
rm -rf "$out/.check"
script=$(readlink -f "${BASH_SOURCE[0]}")
cpus=${CPUS:-1}
array=$(sbatch --parsable --job-name=sailtow-mc --array="1-$n" --cpus-per-task="$cpus" \
  --output="$out/slurm-%A_%a.out" "$script" "$out" "$n" "$@")
array=${array%%;*}
merge=$(sbatch --parsable --job-name=sailtow-mc-merge --dependency="afterany:$array" \
  --export=ALL,SAILTOW_MC_MERGE=1 --output="$out/merge-%j.out" "$script" "$out" "$n")
merge=${merge%%;*}
echo "submitted: array job $array (shards 1..$n into $out/shard-K), merge job $merge (into $out/merged)"
