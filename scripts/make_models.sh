#!/usr/bin/env bash
# Regenerate the three shipped models from the data generator's seeds (`make models`).
#   1. simulated data: train split seed 1 (2000 scenes), unseen-object test split seed 2 (500 scenes),
#      unless data/train and data/test already exist (FORCE_DATA=1 regenerates them);
#   2. for fsg, ggcnn2-rgbd, ggcnn2-depth: train (2 threads, bf16 autocast) -> fold DO-Conv ->
#      ONNX export + parity -> `fsg eval` on the test split -> models/<name>.onnx + models/<name>.json.
# Env: PY (python), TRAIN_SCENES, TEST_SCENES, EPOCHS, FSG_MAX_MIN / BASE_MAX_MIN (training time caps).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
TRAIN_SCENES=${TRAIN_SCENES:-2000}
TEST_SCENES=${TEST_SCENES:-500}
EPOCHS=${EPOCHS:-40}
FSG_MAX_MIN=${FSG_MAX_MIN:-14}
BASE_MAX_MIN=${BASE_MAX_MIN:-8}
export OMP_NUM_THREADS=2

if [[ "${FORCE_DATA:-0}" == 1 || ! -e data/READY_train ]]; then
  $PY -m fsg.cli data generate --out data/train --split train --scenes "$TRAIN_SCENES" --seed 1
  touch data/READY_train
fi
if [[ "${FORCE_DATA:-0}" == 1 || ! -e data/READY_test ]]; then
  $PY -m fsg.cli data generate --out data/test --split test --scenes "$TEST_SCENES" --seed 2
  touch data/READY_test
fi

mkdir -p runs/cache models
rm -f runs/cache/train.pkl runs/cache/test.pkl  # pre-processed crops of THIS data, rebuilt once
for name in fsg ggcnn2-rgbd ggcnn2-depth; do
  cap=$BASE_MAX_MIN; lr=3e-3
  [[ $name == fsg ]] && { cap=$FSG_MAX_MIN; lr=1e-3; }  # 3e-3 killed every ReLU of FSG (constant output)
  $PY -m fsg.cli release --model "$name" --train data/train --test data/test --lr "$lr" \
      --models models --runs runs --epochs "$EPOCHS" --max-minutes "$cap" --threads 2 \
      --train-cache runs/cache/train.pkl --test-cache runs/cache/test.pkl
done
$PY -m fsg.train.report models > docs/model-results.md
echo "models written to models/; results table in docs/model-results.md"
