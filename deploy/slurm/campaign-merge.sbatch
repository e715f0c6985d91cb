#!/usr/bin/env bash
# The merge job of the AQWUA campaign on Slurm (README, "The campaign on a cluster"): runs after
# every array task of campaign-array.sbatch succeeded (`--dependency=afterok:<array job id>`),
# merges OUT/shard-0..N-1.sqlite into OUT/campaign.sqlite and writes the report to OUT/report.
#
#   sbatch --dependency=afterok:JOB campaign-merge.sbatch TOOLS OUT N [FAILURE_ENERGY_J]
#SBATCH --job-name=aqwua-campaign-merge
#SBATCH --ntasks=1
set -euo pipefail

bad() { echo "campaign-merge.sbatch: $*" >&2; exit 2; }

[ "$#" -ge 3 ] && [ "$#" -le 4 ] || bad "usage: campaign-merge.sbatch TOOLS OUT N [FAILURE_ENERGY_J]"
tools=$1 out=$2 shards=$3 failure_energy=${4:-}
[ -x "$tools" ] || bad "TOOLS $tools is not an executable file"
[ -d "$out" ] || bad "OUT $out is not a directory"
[[ "$shards" =~ ^[1-9][0-9]*$ ]] || bad "N $shards is not a positive integer"
databases=()
for ((k = 0; k < shards; k++)); do
  [ -f "$out/shard-$k.sqlite" ] || bad "shard database $out/shard-$k.sqlite is missing"
  databases+=("$out/shard-$k.sqlite")
done

"$tools" campaign merge --db "$out/campaign.sqlite" "${databases[@]}"
report=(--db "$out/campaign.sqlite" --report "$out/report")
[ -z "$failure_energy" ] || report+=(--failure-energy "$failure_energy")
"$tools" campaign report "${report[@]}"
