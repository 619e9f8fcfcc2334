#!/usr/bin/env bash
# Integration tests of uav_fleet_env with other libraries (issue 6), each library set in its own
# virtual environment, since some pin versions the core suite must not get (RLlib: gymnasium 1.2.2).
#
#   bash .ci/integrations.sh            # integ (SB3, TorchRL, Tianshou; newest) + compat (pz 1.26)
#   bash .ci/integrations.sh --rllib    # ... and RLlib (heavier: ~1 GB of wheels on a cold cache)
#   bash .ci/integrations.sh --fresh    # delete the venvs first (what a new machine does)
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
for arg in "$@"; do
  case "$arg" in
    --fresh) FRESH=1 ;;
    --rllib) RLLIB=1 ;;
    -h|--help) sed -n '2,13p' "$0"; exit 0 ;;
    *) echo "unknown argument $arg (see --help)" >&2; exit 2 ;;
  esac
done

# name | packages (lower bounds = the extras proposed for pyproject) | versions the tests expect
ENVS=(
  "integ|stable-baselines3>=2.4 torchrl>=0.15 tianshou>=2.0||"
  "compat|pettingzoo==1.26.1 gymnasium==1.2.2 stable-baselines3>=2.4|1.26|1.2"
)
[ "$RLLIB" = 1 ] && ENVS+=("rllib|ray[rllib]>=2.60||1.2")

TESTS=(tests/test_integrations.py tests/test_wrappers.py tests/test_vector_env.py tests/test_marl_benchmark.py
       uav_fleet_env/wrappers uav_fleet_env/batched)
status=0
t_all=$SECONDS
summary=()
for spec in "${ENVS[@]}"; do
  IFS='|' read -r name pkgs expect_pz expect_gym <<<"$spec"
  venv="$VENVS/$name"
  t0=$SECONDS
  echo "=== [$name] venv $venv"
  [ "$FRESH" = 1 ] && rm -rf "$venv"
  [ -x "$venv/bin/python" ] || "$PYTHON" -m venv "$venv"
  log="$venv/pip-install.log"
  # shellcheck disable=SC2086  # $pkgs is a list of requirement specifiers
  if ! "$venv/bin/python" -m pip install --disable-pip-version-check \
      "$TORCH" "$ROOT" $pkgs "pytest>=7.4" "hypothesis>=6.80" >"$log" 2>&1; then
    tail -n 40 "$log"
    status=1
    summary+=("[$name] INSTALL FAILED after $((SECONDS - t0))s (log: $log)")
    continue
  fi
  t_install=$((SECONDS - t0))
  "$venv/bin/python" -m pip list 2>/dev/null \
    | grep -iE "^(torch|numpy|gymnasium|pettingzoo|supersuit|stable.baselines3|torchrl|tensordict|tianshou|ray) " \
    | tr -s ' ' | paste -sd' ' | sed "s/^/[$name] versions: /"
  t1=$SECONDS
  if (cd "$ROOT" && env PYTHONPATH="$ROOT" UAV_EXPECT_PETTINGZOO="$expect_pz" \
        UAV_EXPECT_GYMNASIUM="$expect_gym" "$venv/bin/python" -m pytest -q -rs \
        -p no:cacheprovider "${TESTS[@]}"); then
    result=passed
  else
    result=FAILED
    status=1
  fi
  summary+=("[$name] $result: install ${t_install}s, tests $((SECONDS - t1))s")
done
[ "$RLLIB" = 1 ] || summary+=("[rllib] not run (pass --rllib or UAV_CI_RLLIB=1)")
echo "=== integration summary (total $((SECONDS - t_all))s)"
printf '%s\n' "${summary[@]}"
exit "$status"
