#!/usr/bin/env bash
# Integration tests of uav_fleet_env with other libraries (issue 6), each library set in its own
# virtual environment, since some pin versions the core suite must not get (RLlib: gymnasium 1.2.2).
#
#   bash .ci/integrations.sh            # integ (SB3, TorchRL, Tianshou; newest), compat (pz 1.26)
#                                       # and benchmarl (BenchMARL 1.5.2, torchrl 0.11)
#   bash .ci/integrations.sh --rllib    # ... and RLlib (heavier: ~1 GB of wheels on a cold cache)
#   bash .ci/integrations.sh --fresh    # delete the venvs first (what a new machine does)
#   bash .ci/integrations.sh --only benchmarl   # one environment (any name of ENVS below)
#   UAV_VENVS=/some/dir bash .ci/integrations.sh   # where the venvs live (default: .venvs of the clone)
#
# The project is installed non-editable (for its dependencies) and the tests run against this
# working tree (PYTHONPATH + cwd), so the venvs never point at a CI clone that is later deleted.
# torch is pinned to the machine's local CPU wheel in every pip call, so no library pulls a
# multi-GB CUDA build. Exit status: non-zero if any environment's tests failed.
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENVS="${UAV_VENVS:-$ROOT/.venvs}"
PYTHON="${PYTHON:-python3.11}"
command -v "$PYTHON" >/dev/null || PYTHON=python3
TORCH="torch==2.13.0"
FRESH=0
RLLIB="${UAV_CI_RLLIB:-0}"
ONLY=""
while [ $# -gt 0 ]; do
  case "$1" in
    --fresh) FRESH=1 ;;
    --rllib) RLLIB=1 ;;
    --only) ONLY="${2:?--only needs an environment name}"; shift ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
  shift
done

# name | packages (lower bounds as in pyproject's extras; integ: the newest releases) | versions
# the tests expect | packages installed first with --no-deps (their requirements are in packages)
ENVS=(
  "integ|stable-baselines3>=2.4 torchrl>=0.15 tianshou>=2.0|||"
  "compat|pettingzoo==1.26.1 gymnasium==1.2.2 stable-baselines3>=2.4|1.26|1.2|"
  # BenchMARL's requirements (torchrl<0.12, tqdm, hydra-core, numpy) but torchvision and av<14,
  # which only record videos: our task renders none, and tests/test_benchmarl.py checks that
  # torchvision is never imported. Why not install it: PyPI's torchvision pins one torch built for
  # CUDA; beside the CPU wheel pinned here it does not even import (operator torchvision::nms does
  # not exist), and with any other torch it pulls a multi-GB CUDA build. Without it nothing here
  # pins torch, so a fresh machine builds the same small CPU venv. (pip's warning that benchmarl's
  # torchvision and av are missing, in the log, is expected.)
  "benchmarl|torchrl>=0.11,<0.12 tensordict>=0.11 hydra-core tqdm|||benchmarl==1.5.2"
)
[ "$ONLY" = rllib ] && RLLIB=1
[ "$RLLIB" = 1 ] && ENVS+=("rllib|ray[rllib]>=2.60||1.2|")
if [ -n "$ONLY" ] && ! printf '%s\n' "${ENVS[@]}" | grep -q "^$ONLY|"; then
  echo "--only $ONLY: no such environment (integ, compat, benchmarl, rllib)" >&2
  exit 2
fi

TESTS=(tests/test_integrations.py tests/test_wrappers.py tests/test_vector_env.py tests/test_native_sb3_v1.py tests/test_marl_benchmark.py
       uav_fleet_env/wrappers uav_fleet_env/batched)
# BenchMARL's own test, and TorchRL's tests on the torchrl BenchMARL pins (test_marl_benchmark's
# mappo_torchrl needs torchrl 0.13: not here)
BENCHMARL_TESTS=(tests/test_benchmarl.py tests/test_integrations.py uav_fleet_env/integrations)
status=0
t_all=$SECONDS
summary=()
for spec in "${ENVS[@]}"; do
  IFS='|' read -r name pkgs expect_pz expect_gym no_deps <<<"$spec"
  [ -n "$ONLY" ] && [ "$name" != "$ONLY" ] && continue
  tests=("${TESTS[@]}")
  [ "$name" = benchmarl ] && tests=("${BENCHMARL_TESTS[@]}")
  venv="$VENVS/$name"
  t0=$SECONDS
  echo "=== [$name] venv $venv"
  [ "$FRESH" = 1 ] && rm -rf "$venv"
  [ -x "$venv/bin/python" ] || "$PYTHON" -m venv "$venv"
  log="$venv/pip-install.log"
  : >"$log"
  # shellcheck disable=SC2086  # $no_deps and $pkgs are lists of requirement specifiers
  if ! { [ -z "$no_deps" ] || "$venv/bin/python" -m pip install --disable-pip-version-check \
           --no-deps $no_deps >>"$log" 2>&1; } ||
     ! "$venv/bin/python" -m pip install --disable-pip-version-check \
         "$TORCH" "$ROOT" $pkgs "pytest>=7.4" "hypothesis>=6.80" >>"$log" 2>&1; then
    tail -n 40 "$log"
    status=1
    summary+=("[$name] INSTALL FAILED after $((SECONDS - t0))s (log: $log)")
    continue
  fi
  t_install=$((SECONDS - t0))
  "$venv/bin/python" -m pip list 2>/dev/null \
    | grep -iE "^(torch|numpy|gymnasium|pettingzoo|supersuit|stable.baselines3|torchrl|tensordict|tianshou|ray|benchmarl|hydra.core|torchvision) " \
    | tr -s ' ' | paste -sd' ' | sed "s/^/[$name] versions: /"
  t1=$SECONDS
  if (cd "$ROOT" && env PYTHONPATH="$ROOT" UAV_EXPECT_PETTINGZOO="$expect_pz" \
        UAV_EXPECT_GYMNASIUM="$expect_gym" "$venv/bin/python" -m pytest -q -rs \
        -p no:cacheprovider "${tests[@]}"); then
    result=passed
  else
    result=FAILED
    status=1
  fi
  summary+=("[$name] $result: install ${t_install}s, tests $((SECONDS - t1))s")
done
[ "$RLLIB" = 1 ] || [ -n "$ONLY" ] || summary+=("[rllib] not run (pass --rllib or UAV_CI_RLLIB=1)")
echo "=== integration summary (total $((SECONDS - t_all))s)"
printf '%s\n' "${summary[@]}"
exit "$status"
