#!/usr/bin/env bash
# One shard of the AQWUA Monte Carlo campaign per task of a Slurm job array (README, "The
# campaign on a cluster"). Array task K of N flies the seeds of shard K/N into OUT/shard-K.sqlite.
#
#   sbatch --array=0-$((N - 1)) campaign-array.sbatch TOOLS OUT CAVES FIRST_SEED N [CAMPAIGN OPTION]...
#
# TOOLS is the `tools` binary, OUT a directory every node sees; the campaign options (e.g.
# `--edge-cost dynamic`, `--faults FILE`) go unchanged to every shard, so all shards fly one
# campaign definition. A requeued task resumes its shard database. submit.sh submits this with
# the merge job behind it.
#SBATCH --job-name=aqwua-campaign
#SBATCH --ntasks=1
set -euo pipefail

bad() { echo "campaign-array.sbatch: $*" >&2; exit 2; }

[ "$#" -ge 5 ] || bad "usage: campaign-array.sbatch TOOLS OUT CAVES FIRST_SEED N [CAMPAIGN OPTION]..."
tools=$1 out=$2 caves=$3 first_seed=$4 shards=$5
shift 5
[ -x "$tools" ] || bad "TOOLS $tools is not an executable file"
[ -d "$out" ] || bad "OUT $out is not a directory"
[[ "$shards" =~ ^[1-9][0-9]*$ ]] || bad "N $shards is not a positive integer"
k=${SLURM_ARRAY_TASK_ID:-}
[[ "$k" =~ ^[0-9]+$ ]] || bad "SLURM_ARRAY_TASK_ID is unset: submit with sbatch --array=0-$((shards - 1))"
[ "$k" -lt "$shards" ] || bad "array task $k is not below N $shards"

echo "shard $k/$shards of $caves caves from seed $first_seed on $(hostname) (job ${SLURM_JOB_ID:-?})"
exec "$tools" campaign --caves "$caves" --first-seed "$first_seed" --shard "$k/$shards" \
  --db "$out/shard-$k.sqlite" --jobs "${SLURM_CPUS_PER_TASK:-1}" "$@"
