#!/usr/bin/env bash
# The README's allocator tables: every pretrained allocator in the paired harness next to every
# baseline and the oracle, 1000 episodes, seed 0 (disjoint from the training-time evaluation).
#   bash scripts/evaluate_allocators.sh            (about 10 minutes on one core)
set -euo pipefail
cd "$(dirname "$0")/.."
p=allocator/pretrained
for n in 4 8 12; do
  python -m allocator.evaluate "$p/uav_fleet_v0-n$n.pt" --episodes 1000 --seed 0 \
    --out "results/allocator-n$n.json" --overwrite
done
python -m allocator.evaluate "$p/uav_fleet_v0-n4.pt" "$p/uav_fleet_v0-n4-gaussian-softmax.pt" \
  "$p/uav_fleet_v0-n4-logistic-normal.pt" --names dirichlet gaussian-softmax logistic-normal \
  --episodes 1000 --seed 0 --out results/allocator-n4-families.json --overwrite
