#!/usr/bin/env bash
# Reproduces allocator/pretrained/ and the README's allocator tables (hours on 2 cores).
#   bash scripts/train_allocators.sh [RUNS_DIR]
# Two trainings run at once (one torch thread each); then the best seed per fleet size is
# exported and every checkpoint is evaluated in the paired harness over 1000 episodes.
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-runs/allocators}
steps=${STEPS:-30000}
mkdir -p "$runs" results

train() {  # name, then train.py arguments
  local name=$1; shift
  [ -f "$runs/$name/last.pt" ] && { python allocator/train.py --resume "$runs/$name"; return; }
  python allocator/train.py --total-steps "$steps" --out "$runs/$name" "$@"
}

jobs=(
  "n4-dirichlet-s0 --fleet-size 4 --policy dirichlet --seed 0"
  "n4-dirichlet-s1 --fleet-size 4 --policy dirichlet --seed 1"
  "n4-gaussian-softmax-s0 --fleet-size 4 --policy gaussian-softmax --seed 0"
  "n4-logistic-normal-s0 --fleet-size 4 --policy logistic-normal --seed 0"
  "n8-dirichlet-s0 --fleet-size 8 --policy dirichlet --seed 0"
  "n8-dirichlet-s1 --fleet-size 8 --policy dirichlet --seed 1"
  "n12-dirichlet-s0 --fleet-size 12 --policy dirichlet --seed 0"
  "n12-dirichlet-s1 --fleet-size 12 --policy dirichlet --seed 1"
)
for job in "${jobs[@]}"; do
  # shellcheck disable=SC2086
  train $job > "$runs/${job%% *}.log" 2>&1 &
  while [ "$(jobs -rp | wc -l)" -ge 2 ]; do sleep 5; done
done
wait

python scripts/select_pretrained.py "$runs" --out allocator/pretrained
