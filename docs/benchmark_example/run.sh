#!/usr/bin/env bash
# The benchmark example of docs/benchmark_example/README.md, end to end (from the repository root):
#   docs/benchmark_example/run.sh [STORE] [SETS]      (defaults /tmp/gg22/store, /tmp/gg22/sets)
# A reference grid job of YCB 025_mug (2 cm, SO(3) level 1, simulated), three built-in sampler evaluations, two
# uploaded grasp sets in two formats, and the report in docs/benchmark_example/.
set -euo pipefail
STORE=${1:-/tmp/gg22/store}
SETS=${2:-/tmp/gg22/sets}
export GRASPGRID_YCB_DIR=${GRASPGRID_YCB_DIR:-../shared/data/ycb}
GG=".venv/bin/graspgrid"
PY=".venv/bin/python"
EPS=(--eps 0.4363 0.8727 --robust-eps 0.4363)   # 1x and 2x the reference's resolution (ω·step + (60°/2^L)/2)
mkdir -p "$SETS"

$GG grid-size --object ycb:025_mug --step 0.02 --level 1
$GG run --object ycb:025_mug --step 0.02 --level 1 --store "$STORE" --workers 2 -q > "$SETS/run.json"
REF=$($PY -c 'import json,sys; print(json.load(open(sys.argv[1]))["job_id"])' "$SETS/run.json")

evals=()
for s in "uniform" "approach --param alpha=pi/2 --param beta=0" "antipodal --param alpha=pi/6 --param s_min=0"; do
  # shellcheck disable=SC2086  # $s is the sampler and its --param options
  $GG evaluate --job "$REF" --sampler $s --n 2000 --seed 0 "${EPS[@]}" --store "$STORE" -q > "$SETS/eval.json"
  evals+=(--evaluation "$($PY -c 'import json,sys; print(json.load(open(sys.argv[1]))["evaluation_id"])' "$SETS/eval.json")")
done

$GG sample --object ycb:025_mug --sampler zhou --n 1500 --seed 7 --out "$SETS/zhou_draws.npy" -q
$PY docs/benchmark_example/make_grasp_sets.py --store "$STORE" --reference "$REF" --draws "$SETS/zhou_draws.npy" --out "$SETS"
$GG score --reference "$REF" --grasps "$SETS/zhou_graspnet.npy" --grasps "$SETS/noisy_cgn.npz" \
  --camera-to-object "$SETS/camera_to_object.npy" "${evals[@]}" "${EPS[@]}" --store "$STORE" --report docs/benchmark_example
