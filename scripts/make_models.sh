#!/usr/bin/env bash
# Regenerate the three shipped models from the data generator's seeds (`make models`).
#   1. simulated data: train split seed 1 (2000 scenes), unseen-object test split seed 2 (500 scenes),
#      unless data/train and data/test already exist (FORCE_DATA=1 regenerates them);
#   2. for fsg, ggcnn2-rgbd, ggcnn2-depth: train (2 threads, bf16 autocast) -> fold DO-Conv ->
#      ONNX export + parity -> `fsg eval` on the test split -> models/<name>.onnx + models/<name>.json.
# Env: PY (python), TRAIN_SCENES, TEST_SCENES, EPOCHS (17), MAX_MIN (a safety time cap per model).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
TRAIN_SCENES=${TRAIN_SCENES:-2000}
TEST_SCENES=${TEST_SCENES:-500}
EPOCHS=${EPOCHS:-17}
MAX_MIN=${MAX_MIN:-90}
export OMP_NUM_THREADS=2

if [[ "${FORCE_DATA:-0}" == 1 || ! -e data/READY_train ]]; then
  $PY -m fsg.cli data generate --out data/train --split train --scenes "$TRAIN_SCENES" --seed 1
  touch data/READY_train
fi
if [[ "${FORCE_DATA:-0}" == 1 || ! -e data/READY_test ]]; then
  $PY -m fsg.cli data generate --out data/test --split test --scenes "$TEST_SCENES" --seed 2
  touch data/READY_test
fi

mkdir -p runs/cache models runs/make
rm -f runs/cache/train.pkl runs/cache/test.pkl  # pre-processed crops of THIS data, rebuilt once
# The shipped run: every model 17 epochs, Adam lr 1e-3 (constant), batch 32, seed 0, patience 8
# (best validation epoch kept), bf16 autocast; FSG with the height loss weighted 10 (plain MSE leaves
# the H head untrained). 17 epochs is where FSG's 25 min budget on 2 threads stopped it in session 1
# (its card records that command); the baselines got 6-7 epochs in 13 min then, and the same 17
# epochs since session 3 (side by side on 1 thread each, about 40 min). 3e-3 killed every ReLU of FSG.
train() {  # name threads minutes [extra args]
  local name=$1 threads=$2 minutes=$3; shift 3
  OMP_NUM_THREADS=$threads $PY -m fsg.cli train --model "$name" --data data/train --out "runs/make/$name" \
      --lr 1e-3 --max-minutes "$minutes" --epochs "$EPOCHS" --patience 8 --threads "$threads" \
      --cache runs/cache/train.pkl "$@"
}
train fsg 2 "$MAX_MIN" --height-weight 10
train ggcnn2-rgbd 1 "$MAX_MIN" & train ggcnn2-depth 1 "$MAX_MIN"; wait
for name in fsg ggcnn2-rgbd ggcnn2-depth; do
  $PY -m fsg.cli release --model "$name" --train data/train --test data/test --models models --runs runs/make \
      --skip-train --threads 2 --test-cache runs/cache/test.pkl
done
$PY -m fsg.train.report models > docs/model-results.md
echo "models written to models/; results table in docs/model-results.md"
