#!/usr/bin/env bash
# Submit the AQWUA Monte Carlo campaign to Slurm (README, "The campaign on a cluster"): a job
# array of N tasks, task K flying shard K/N (campaign-array.sbatch), and behind it a job that
# merges the shards and writes the report (campaign-merge.sbatch, --dependency=afterok).
set -euo pipefail

usage="usage: submit.sh --out DIR [--caves N] [--first-seed S] [--shards N] [--tools PATH] \
[--cpus-per-task C] [--failure-energy J] [--wait] [-- CAMPAIGN OPTION...]"
bad() { echo "submit.sh: $*" >&2; exit 2; }
uint() { [[ "$2" =~ ^[0-9]+$ ]] || bad "$1 $2 is not a non-negative integer"; }
positive() { [[ "$2" =~ ^[1-9][0-9]*$ ]] || bad "$1 $2 is not a positive integer"; }

here=$(cd "$(dirname "$0")" && pwd)
out="" caves=200 first_seed=1 shards=4 cpus=1 failure_energy="" wait=false
tools=$(cd "$here/../.." && pwd)/target/release/tools
while [ "$#" -gt 0 ]; do
  case "$1" in
    --out | --caves | --first-seed | --shards | --tools | --cpus-per-task | --failure-energy)
      [ "$#" -ge 2 ] || bad "$1 needs a value"
      case "$1" in
        --out) out=$2 ;;
        --caves) caves=$2 ;;
        --first-seed) first_seed=$2 ;;
        --shards) shards=$2 ;;
        --tools) tools=$2 ;;
        --cpus-per-task) cpus=$2 ;;
        --failure-energy) failure_energy=$2 ;;
      esac
      shift 2 ;;
    --wait) wait=true; shift ;;
    --) shift; break ;;
    -h | --help) echo "$usage"; exit 0 ;;
    *) bad "unknown argument $1 ($usage)" ;;
  esac
done
[ -n "$out" ] || bad "--out DIR is required (a directory every node of the cluster sees)"
positive --caves "$caves"
uint --first-seed "$first_seed"
positive --shards "$shards"
[ "$shards" -le "$caves" ] || bad "--shards $shards is more than --caves $caves"
[ "$shards" -le 1000 ] || bad "--shards $shards is more than 1000 (Slurm's default MaxArraySize is 1001)"
positive --cpus-per-task "$cpus"
[ -x "$tools" ] || bad "--tools $tools is not an executable file (cargo build --release -p tools)"
command -v sbatch >/dev/null 2>&1 || bad "sbatch not found: this needs a Slurm submit host"
mkdir -p "$out/logs" || bad "--out $out cannot be created"
out=$(cd "$out" && pwd)
tools=$(cd "$(dirname "$tools")" && pwd)/$(basename "$tools")
for k in $(seq 0 $((shards - 1))); do
  [ ! -e "$out/shard-$k.sqlite" ] || echo "submit.sh: $out/shard-$k.sqlite exists: its shard resumes"
done

array=$(sbatch --parsable --array="0-$((shards - 1))" --cpus-per-task="$cpus" \
  --output="$out/logs/shard-%a.out" "$here/campaign-array.sbatch" \
  "$tools" "$out" "$caves" "$first_seed" "$shards" "$@")
array=${array%%;*}
echo "array job $array: $shards shards of $caves caves from seed $first_seed"
merge_args=("$tools" "$out" "$shards")
[ -z "$failure_energy" ] || merge_args+=("$failure_energy")
waiting=()
"$wait" && waiting=(--wait)
merge=$(sbatch --parsable "${waiting[@]}" --dependency="afterok:$array" --kill-on-invalid-dep=yes \
  --output="$out/logs/merge.out" "$here/campaign-merge.sbatch" "${merge_args[@]}") || true
merge=${merge%%;*}
[[ "$merge" =~ ^[0-9]+$ ]] || { echo "submit.sh: the merge job was not submitted" >&2; exit 1; }
if ! "$wait"; then
  echo "merge job $merge after it; report in $out/report (squeue -j $array,$merge)"
  exit 0
fi
# `sbatch --wait` exits 0 for a job cancelled because a shard failed: read the merge job's state.
state=$(scontrol show job -o "$merge" 2>/dev/null | grep -o 'JobState=[A-Z_]*' || true)
if [ "$state" != JobState=COMPLETED ]; then
  echo "submit.sh: merge job $merge ended ${state:-in an unknown state}; logs in $out/logs" >&2
  exit 1
fi
echo "merge job $merge completed: $out/campaign.sqlite, report $out/report/report.md"
