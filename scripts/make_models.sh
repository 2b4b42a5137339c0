#!/usr/bin/env bash
# Regenerate the three shipped models from the data generator's seeds (`make models`).
#   1. simulated data: the randomised world (fsg-sim-6: camera presets, heights 0.55-1.25 m, tilt <= 15 deg,
#      light, table colours and patterns, glass appearance, the parametric sensor with drawn parameters or
#      the stereo sensor, 1-6 objects), train split seed 11 (TRAIN_SCENES), and the layout's unseen-object
#      test split seed 2 (TEST_SCENES), unless data/train6 and data/test5 already exist (FORCE_DATA=1
#      regenerates them; the layout world is byte-identical in fsg-sim-5 and 6, hence test5);
#   2. for fsg, ggcnn2-rgbd, ggcnn2-depth: train (2 threads, bf16 autocast where the CPU has AMX or AVX-512 bf16, else fp32) -> fold DO-Conv ->
#      ONNX export + parity -> `fsg eval` on the test split -> models/<name>.onnx + models/<name>.json;
#   3. FSG's second trunk (the glass-erase run) and `fsg compose` of the two into models/fsg.onnx.
# Env: PY (python), TRAIN_SCENES, TEST_SCENES, EPOCHS (30), MAX_MIN (a safety time cap per model),
#      FSG_HEIGHT_WEIGHT (the height MSE's weight in FSG's loss).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
TRAIN_SCENES=${TRAIN_SCENES:-1800}
TEST_SCENES=${TEST_SCENES:-300}
EPOCHS=${EPOCHS:-30}
FSG_HEIGHT_WEIGHT=${FSG_HEIGHT_WEIGHT:-3}
MAX_MIN=${MAX_MIN:-180}
export OMP_NUM_THREADS=2

if [[ "${FORCE_DATA:-0}" == 1 || ! -e data/READY_train6 ]]; then
  $PY -m fsg.cli data generate --out data/train6 --world random --sensor mix --clutter 6 --split train \
      --scenes "$TRAIN_SCENES" --seed 11 --workers 2
  touch data/READY_train6
fi
if [[ "${FORCE_DATA:-0}" == 1 || ! -e data/READY_test5 ]]; then
  $PY -m fsg.cli data generate --out data/test5 --split test --scenes "$TEST_SCENES" --seed 2 --workers 2
  touch data/READY_test5
fi

mkdir -p runs/cache models runs/make
rm -f runs/cache/train6.pkl runs/cache/test5.pkl  # pre-processed views of THIS data, rebuilt once
# The shipped run: every model the same EPOCHS (30; 15 until session 6: docs/bench/ab_session7_epochs.md),
# Adam cosine-annealed to 5 % of lr 1e-3 over them, batch 32, seed 0, no early stopping (patience = EPOCHS;
# the best validation epoch is kept), bf16 autocast (fp32 on CPUs without native bf16), augmentation with the
# photometric step (fsg.train.augment). The networks see the metric view (fsg.view, 1.4 mm/px).
# FSG trains with plain convolutions (--no-doconv; DO-Conv folds into plain ones for inference anyway):
# with DO-Conv 50-69 % of the ReLU channels of its layers 4-8 died and it reached 45 % top-1 on the
# test split against 69 % without (docs/bench/ab_fsg_nodoconv.md). Its height MSE is weighted
# FSG_HEIGHT_WEIGHT (the A/B in docs/model.md) and its log-variance head learns the Gaussian NLL on
# detached features. A run cut by MAX_MIN continues with RESUME=1 (fsg train --resume).
train() {  # name threads minutes lr [extra args]
  local name=$1 threads=$2 minutes=$3 lr=$4; shift 4
  OMP_NUM_THREADS=$threads $PY -m fsg.cli train --model "$name" --data data/train6 --out "runs/make/$name" \
      --lr "$lr" --lr-schedule cosine --max-minutes "$minutes" --epochs "$EPOCHS" --patience "$EPOCHS" \
      --threads "$threads" --cache runs/cache/train6.pkl ${RESUME:+--resume} "$@"
}
# one thread per run, two runs side by side (the shipped models were trained so: the thread count
# changes float reductions, so a run on another count gives close but not bit-identical weights)
train fsg 1 "$MAX_MIN" 1e-3 --no-doconv --height-weight "$FSG_HEIGHT_WEIGHT" & train ggcnn2-rgbd 1 "$MAX_MIN" 1e-3; wait
train ggcnn2-depth 1 "$MAX_MIN" 1e-3
for name in ggcnn2-rgbd ggcnn2-depth; do
  $PY -m fsg.cli release --model "$name" --train data/train6 --test data/test5 --models models --runs runs/make \
      --skip-train --threads 2 --test-cache runs/cache/test5.pkl
done
# FSG ships as two trunks in one ONNX graph (fsg compose; docs/bench/ab_fsg_composite.md): the run above
# gives the height maps; a second run with glass erased from half the training depth maps (its tall label
# kept) and the standardised colour input gives the quality, angle and width maps (2 threads, fp32: the
# shipped grasp trunk was trained so, on a 2-core AVX2 CPU, 13 277 s).
$PY -m fsg.cli release --model fsg --train data/train6 --test data/test5 --models runs/make/height --runs runs/make \
    --skip-train --threads 2 --test-cache runs/cache/test5.pkl
OMP_NUM_THREADS=2 $PY -m fsg.cli train --model fsg --data data/train6 --out runs/make-grasp/fsg --cache runs/cache/train6.pkl \
    --no-doconv --height-weight "$FSG_HEIGHT_WEIGHT" --lr 1e-3 --lr-schedule cosine --epochs "$EPOCHS" --patience "$EPOCHS" \
    --threads 2 --glass-erase 0.5 --rgb-norm standardise --autocast fp32 --max-minutes "$((MAX_MIN * 2))" ${RESUME:+--resume}
$PY -m fsg.cli release --model fsg --train data/train6 --test data/test5 --models runs/make-grasp/models --runs runs/make-grasp \
    --skip-train --threads 2 --test-cache runs/cache/test5.pkl
$PY -m fsg.cli compose --grasp runs/make-grasp/models/fsg.onnx --height runs/make/height/fsg.onnx --out models/fsg.onnx \
    --data data/test5 --test data/test5 --test-cache runs/cache/test5.pkl --threads 2
$PY -m fsg.train.report models > docs/model-results.md
# the out-of-distribution suite (fsg.train.ood), generated under data/ood when missing
$PY -m fsg.cli eval --suite ood --scenes "${OOD_SCENES:-100}" --workers 2 --json docs/bench/ood.json --write-cards \
    --model models/fsg.onnx models/ggcnn2-rgbd.onnx models/ggcnn2-depth.onnx > docs/bench/ood.md
echo "models written to models/; results table in docs/model-results.md"
