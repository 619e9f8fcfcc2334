#!/usr/bin/env bash
# The README's allocator tables: every pretrained allocator in the paired harness next to every
# baseline and the oracle, 1000 episodes, seed 0 (disjoint from the training-time evaluation).
#   bash scripts/evaluate_allocators.sh [RUNS_DIR]   (about 20 minutes on one core)
# With RUNS_DIR (the runs of scripts/train_allocators.sh) it also evaluates every seed's best.pt
# of the Dirichlet runs (results/allocator[-direct]-seeds-n{N}.json) and of every family at N = 4,
# residual and direct (results/allocator[-direct]-seeds-n4-families.json), and measures the critics'
# resolution (results/critic_resolution-n{N}.json, scripts/critic_resolution.py).
set -euo pipefail
cd "$(dirname "$0")/.."
p=allocator/pretrained
for mode in "" -direct; do  # residual actions (the default), then the paper's direct actions
  for n in 4 8 12; do
    python -m allocator.evaluate "$p/uav_fleet_v0-n$n$mode.pt" --episodes 1000 --seed 0 \
      --out "results/allocator$mode-n$n.json" --overwrite
  done
  python -m allocator.evaluate "$p/uav_fleet_v0-n4$mode.pt" \
    "$p/uav_fleet_v0-n4-gaussian-softmax$mode.pt" "$p/uav_fleet_v0-n4-logistic-normal$mode.pt" \
    --names dirichlet gaussian-softmax logistic-normal \
    --episodes 1000 --seed 0 --out "results/allocator$mode-n4-families.json" --overwrite
done
runs=${1:-}
[ -n "$runs" ] || exit 0
for mode in "" direct-; do  # every seed of every family at N = 4
  ckpts=() names=()
  for family in dirichlet gaussian-softmax logistic-normal; do
    for seed in 0 1 2; do
      ckpts+=("$runs/${mode}n4-$family-s$seed/best.pt") names+=("$family-s$seed")
    done
  done
  python -m allocator.evaluate "${ckpts[@]}" --names "${names[@]}" --episodes 1000 --seed 0 \
    --out "results/allocator-${mode}seeds-n4-families.json" --overwrite
done
for n in 4 8 12; do
  python -m allocator.evaluate "$runs"/n$n-dirichlet-s{0,1,2}/best.pt --names s0 s1 s2 \
    --episodes 1000 --seed 0 --out "results/allocator-seeds-n$n.json" --overwrite
  [ "$n" = 4 ] || python -m allocator.evaluate "$runs"/direct-n$n-dirichlet-s{0,1,2}/best.pt \
    --names s0 s1 s2 --episodes 1000 --seed 0 --out "results/allocator-direct-seeds-n$n.json" \
    --overwrite  # (at N = 4 with the families above)
  python scripts/critic_resolution.py "$runs/n$n-dirichlet-s0/last.pt" --episodes 200 --seed 0 \
    --out "results/critic_resolution-n$n.json" --overwrite
done
