#!/usr/bin/env bash
# Create .venv/ and install riskplan (editable) with every dependency from requirements.txt.
#   ./setup.sh                 the BSD-compatible set
#   ./setup.sh --with-checker  also `triangle` (Shewchuk's Triangle: non-free, no commercial use without
#                              permission), which CommonRoad's valid_solution needs for its road-boundary part
set -euo pipefail
WITH_CHECKER=0
for arg in "$@"; do
  case "$arg" in
    --with-checker) WITH_CHECKER=1 ;;
    -h|--help) sed -n 2,5p "$0"; exit 0 ;;
    *) echo "setup.sh: error: unknown option $arg (known: --with-checker)" >&2; exit 2 ;;
  esac
done
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
if ! "$PY" -c 'import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else 1)'; then
  echo "setup.sh: error: Python 3.11 is required (the CommonRoad route/velocity planners need < 3.12); got $("$PY" --version 2>&1)" >&2
  exit 2
fi
for tool in gcc make; do
  command -v "$tool" >/dev/null || { echo "setup.sh: error: $tool is needed (acados builds its solvers at run time)" >&2; exit 2; }
done
[ -x .venv/bin/python ] || "$PY" -m venv .venv
PIP=(.venv/bin/python -m pip --disable-pip-version-check)
echo "== installing the pinned dependency set (requirements.txt)"
"${PIP[@]}" install -q -r requirements.txt
echo "== installing wale-net 3.0.3 (WaleNet prediction; --no-deps: its declared GUI opencv, tensorboard, ... are not needed)"
"${PIP[@]}" install -q --no-deps wale-net==3.0.3
# comma-deps-acados ships a slim casadi without IPOPT/fatrop that can overwrite pip's casadi
echo "== restoring the full casadi 3.8.2 (IPOPT, fatrop)"
"${PIP[@]}" install -q --force-reinstall --no-deps casadi==3.8.2
.venv/bin/python -c "import casadi as ca, sys; sys.exit(0 if ca.has_nlpsol('ipopt') and ca.has_nlpsol('fatrop') else 1)" \
  || { echo "setup.sh: error: casadi lacks IPOPT or fatrop after install" >&2; exit 1; }
if [ "$WITH_CHECKER" = 1 ]; then
  echo "== installing the optional checker extra: triangle (non-free licence, see README)"
  "${PIP[@]}" install -q --no-deps "triangle==20250106"
fi
echo "== installing riskplan (editable)"
"${PIP[@]}" install -q --no-deps --no-build-isolation -e .
# pip check, except the packages wale-net declares but its prediction code never imports (installed --no-deps)
if ! check_out=$("${PIP[@]}" check 2>&1); then
  rest=$(printf '%s\n' "$check_out" | grep -v '^wale-net 3\.0\.3 requires ' || true)
  if [ -n "$rest" ]; then printf '%s\n' "$rest" >&2; exit 1; fi
fi
echo "== compiling the planners' numba kernels into numba's cache (riskplan warmup; about a minute, once)"
.venv/bin/riskplan -q warmup
echo "== riskplan doctor"
.venv/bin/riskplan doctor
