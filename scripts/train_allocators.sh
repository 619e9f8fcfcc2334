#!/usr/bin/env bash
# Reproduces allocator/pretrained/ and the README's allocator table (about 4 h on 2 cores: 30 min for the 15 residual runs).
#   bash scripts/train_allocators.sh [RUNS_DIR] [JOB_NAME ...]
# Runs the trainings below, PARALLEL at a time (default 2, one torch thread each), resumes any
# that a previous call left unfinished, then exports the best seed per fleet size and policy.
# Evaluate afterwards with scripts/evaluate_allocators.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-runs/allocators}
shift || true
parallel=${PARALLEL:-2}
# --sac.fused-adam false: the committed runs predate the fused default (docs/allocator.md#speed)
common=(--total-steps 10000 --eval-every 2000 --sac.entropy.initial-gap 1.0 --sac.entropy.gap-step 0.5 --sac.fused-adam false)
# The paper's setup: the policy flies its action directly, one learning rate 1e-4 (Table 1),
# flat random warm-up, no critic burn-in; 4 fleets per step, as the reported direct runs had.
paper=(--features.action direct --sac.lr 1e-4 --sac.actor-lr 1e-4 --warmup-policy random --actor-delay 0 --num-envs 4)
declare -A jobs=()
for seed in 0 1 2; do  # the default: residual actions on the wear_aware_tuned prior
  for n in 4 8 12; do jobs[n$n-dirichlet-s$seed]="--n-uavs $n --sac.policy dirichlet --seed $seed"; done
  for policy in gaussian-softmax logistic-normal; do
    jobs[n4-$policy-s$seed]="--n-uavs 4 --sac.policy $policy --seed $seed"
  done
done
for seed in 0 1 2; do  # the paper's direct actions: every family with the same seeds at N = 4
  for policy in dirichlet gaussian-softmax logistic-normal; do
    jobs[direct-n4-$policy-s$seed]="${paper[*]} --n-uavs 4 --sac.policy $policy --seed $seed"
  done
done
for seed in 0 1 2; do
  for n in 8 12; do jobs[direct-n$n-dirichlet-s$seed]="${paper[*]} --n-uavs $n --sac.policy dirichlet --seed $seed"; done
done
names=("$@")
[ ${#names[@]} -gt 0 ] || names=(
  n12-dirichlet-s{0,1,2} n8-dirichlet-s{0,1,2} n4-dirichlet-s{0,1,2}
  n4-gaussian-softmax-s{0,1,2} n4-logistic-normal-s{0,1,2}
  direct-n12-dirichlet-s{0,1,2} direct-n8-dirichlet-s{0,1,2}
  direct-n4-dirichlet-s{0,1,2} direct-n4-gaussian-softmax-s{0,1,2}
  direct-n4-logistic-normal-s{0,1,2})
mkdir -p "$runs"
for name in "${names[@]}"; do
  if [ -f "$runs/$name/last.pt" ]; then
    # Resume only the run this job trains (train.py refuses run directories of other versions).
    want="residual on wear_aware_tuned, 32 fleets"; case "$name" in direct-*) want="direct, 4 fleets" ;; esac
    have=$(python -c 'import json, sys
c = json.load(open(sys.argv[1]))["config"]
a, f = c["features"]["action"], c["features"]
print((a if a == "direct" else a + " on " + f["prior"]) + ", " + str(c["num_envs"]) + " fleets")' "$runs/$name/config.json")
    if [ "$have" != "$want" ]; then
      echo "$runs/$name holds a run of $have, the job $name wants $want: use another RUNS_DIR" >&2
      exit 1
    fi
    cmd=(python allocator/train.py --resume "$runs/$name")
  else
    # shellcheck disable=SC2206  # the job's arguments are words
    cmd=(python allocator/train.py "${common[@]}" ${jobs[$name]} --out "$runs/$name")
  fi
  echo "${cmd[*]}"
  "${cmd[@]}" > "$runs/$name.log" 2>&1 &
  while [ "$(jobs -rp | wc -l)" -ge "$parallel" ]; do sleep 5; done
done
wait
# With direct actions, 8 and 12 UAVs were still improving at 10,000 steps (longer episodes:
# slower value propagation): they continue, exactly, to 30,000.
for name in "${names[@]}"; do
  case "$name" in direct-n8-*|direct-n12-*)
    python allocator/train.py --resume "$runs/$name" --total-steps 30000 > "$runs/$name.resume.log" 2>&1 &
    while [ "$(jobs -rp | wc -l)" -ge "$parallel" ]; do sleep 5; done ;;
  esac
done
wait
python scripts/select_pretrained.py "$runs" --out allocator/pretrained
