#!/usr/bin/env bash
# A/B of `dlgjk bench gjk`, `bench guard` and `bench paper` between an earlier revision
# (A) and the working tree (B), in one sitting: A, B, A, B for gjk and guard, then
# paper once each on a 200,000-state sample. A is a git worktree of REV with its own
# native build; each run's JSON goes to OUT (default ab-results/).
#
#     bash tools/ab_bench.sh REV [OUT]
#
# A revision from before the command line moved to dlgjk_jax/cli runs as
# `python -m dlgjk_jax.tools.cli`; later ones as `python -m dlgjk_jax.cli`.
set -euo pipefail
rev=${1:?usage: tools/ab_bench.sh REV [OUT]}
here=$(git rev-parse --show-toplevel)
out=$(realpath -m "${2:-ab-results}")
py=${PYTHON:-$here/.venv/bin/python}
work=$(mktemp -d)
trap 'git -C "$here" worktree remove --force "$work/a" >/dev/null 2>&1 || true; rm -rf "$work"' EXIT
git -C "$here" worktree add -q "$work/a" "$rev"
(cd "$work/a" && "$py" setup.py build_ext --inplace >/dev/null && rm -rf build)
entry() { if [ -d "$1/dlgjk_jax/cli" ]; then echo dlgjk_jax.cli; else echo dlgjk_jax.tools.cli; fi; }
run() {  # run SIDE ROOT ARGS...: one `dlgjk ARGS --json` from ROOT's code, outside both trees
  local side=$1 root=$2; shift 2
  (cd "$work" && PYTHONPATH=$root "$py" -m "$(entry "$root")" "$@" --json)
}
mkdir -p "$out"
for round in 1 2; do
  for bench in gjk guard; do
    run A "$work/a" bench $bench > "$out/${bench}_A$round.json"
    run B "$here" bench $bench > "$out/${bench}_B$round.json"
  done
done
run A "$work/a" bench paper --states 200000 --no-progress > "$out/paper_A.json"
run B "$here" bench paper --states 200000 --no-progress > "$out/paper_B.json"
echo "$out"
