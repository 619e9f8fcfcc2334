#!/usr/bin/env bash
# Trains the runs of the set allocator's comparison (issue 17; docs/set_allocator.md):
#   bash scripts/train_set_allocators.sh [RUNS_DIR] [JOB_NAME ...]
# set-s<seed>: one permutation-equivariant policy on fleets of 4, 8 and 12 UAVs at once;
# mlp-n<N>-s<seed>: the fixed-size MLP at each N with the same seeds (5 at N = 4, the first 3
# at 8 and 12: the budget of one session), steps and settings;
# set-n<N>-s0: the set policy trained at one size N, the reference of two zero-shot sizes.
# All from scratch with direct actions (no prior). PARALLEL at a time (default 2, one torch
# thread each); a job whose run directory exists is resumed if unfinished, skipped if done.
# About 2 h on 2 cores. Then:
#   python scripts/set_allocator_table.py RUNS_DIR --jobs 2 --out results/set-allocator.json
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-runs/set}
shift || true
parallel=${PARALLEL:-2}
# --sac.fused-adam false: the committed runs predate the fused default (docs/allocator.md#speed)
common=(--features.action direct --warmup-policy random --sac.actor-lr 1e-4 --actor-delay 1000 --sac.fused-adam false
        --total-steps 10000 --eval-every 2000)
declare -A jobs=()
for seed in 0 1 2 3 4; do
  jobs[set-s$seed]="--arch set --n-uavs-list 4 8 12 --seed $seed"
  for n in 4 8 12; do jobs[mlp-n$n-s$seed]="--n-uavs $n --seed $seed"; done
done
for n in 6 16; do jobs[set-n$n-s0]="--arch set --n-uavs-list $n --seed 0"; done
names=("$@")
[ ${#names[@]} -gt 0 ] || names=(set-s{0,1,2,3,4} mlp-n4-s{0,1,2,3,4} mlp-n{8,12}-s{0,1,2} set-n{6,16}-s0)
mkdir -p "$runs"
for name in "${names[@]}"; do
  [ -n "${jobs[$name]:-}" ] || { echo "unknown job $name" >&2; exit 2; }
  if [ -f "$runs/$name/best.pt" ] && grep -q "step 10000/10000" "$runs/$name.log" 2>/dev/null; then
    echo "$name: done"; continue
  elif [ -f "$runs/$name/last.pt" ]; then
    cmd=(python allocator/train.py --resume "$runs/$name")
  else
    rm -rf "${runs:?}/$name"  # a run that died before its first checkpoint left nothing to keep
    # shellcheck disable=SC2206  # the job's arguments are words
    cmd=(python allocator/train.py "${common[@]}" ${jobs[$name]} --out "$runs/$name")
  fi
  echo "${cmd[*]}"
  "${cmd[@]}" > "$runs/$name.log" 2>&1 &
  while [ "$(jobs -rp | wc -l)" -ge "$parallel" ]; do sleep 5; done
done
wait
