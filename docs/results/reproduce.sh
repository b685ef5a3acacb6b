#!/usr/bin/env bash
# The exact commands behind docs/results/README.md (a SHORT CPU run: see the README for what it is).
# Usage: docs/results/reproduce.sh [WORK_DIR]   (default /tmp/artimo_eval; nothing derived from the
# licensed data is written into the repository except the figures and tables copied at the end).
set -euo pipefail
WORK=${1:-/tmp/artimo_eval}
mkdir -p "$WORK"

# 1. the prepared dataset (same split for every model: validation_fraction 0.1, seed 0, by take).
#    The report's dataset was made with the equivalent Python call
#    prepare_dataset("../shared/data/bandai-namco-2", PrepareConfig(workers=1, cache_dir=WORK/cache)).
nice -n 10 artimo prepare ../shared/data/bandai-namco-2 --out "$WORK/bandai.npz" --workers 1 --cache-dir "$WORK/cache"

# 2. five models, one after the other, 100 steps of batch 128 (64 for moe) per "epoch" (paper: 100
#    full epochs of ~2,100 steps). The shared machine's load (1-min load 7-12 on 2 cores) allowed 6
#    such epochs for transformer and moe and 2 for lmni, hybrid and regression (lmni was started with
#    --epochs 6 and stopped after epoch 2; the trainer's per-epoch data order and RNG make its first
#    two checkpoints those of an --epochs 2 run).
for model in transformer moe; do
  nice -n 10 artimo train --model "$model" --data "$WORK/bandai.npz" --out "$WORK/runs/$model" \
    --epochs 6 --max-steps 100 --threads 1 --no-progress
done
for model in lmni hybrid regression; do
  nice -n 10 artimo train --model "$model" --data "$WORK/bandai.npz" --out "$WORK/runs/$model" \
    --epochs 2 --max-steps 100 --threads 1 --no-progress
done

# 3a. the style classifier, trained on the real training-split windows of the same data
nice -n 10 python - "$WORK" <<'PY'
import sys
from artimo.policy.dataset import load_dataset
from artimo.policy.style_classifier import StyleClassifier
clf = StyleClassifier.fit(load_dataset(f"{sys.argv[1]}/bandai.npz"))
clf.save(f"{sys.argv[1]}/style_classifier.safetensors")
print(clf.report)
PY

# 3b. per-epoch metrics, Figure 6, Figure A1, Table 1, and the clip measures of each last checkpoint
nice -n 10 artimo evaluate "$WORK"/runs/{transformer,moe,lmni,hybrid,regression} \
  --data "$WORK/bandai.npz" --out "$WORK/report" --max-samples 2000 --table-epoch 2 \
  --quality --clips 7 --clip-seconds 60 --seeds 2 --no-style-requests --style-classifier "$WORK/style_classifier.safetensors"

# 3c. autoregressive rollouts through the run-time controller (10 s, walk forward, style normal, 2 seeds)
nice -n 10 python docs/results/rollouts.py "$WORK" 10
cp "$WORK/rollouts.json" docs/results/

# 4. copy the report (not the style classifier weights) into the repository
cp "$WORK"/report/{figure6_metrics.png,figureA1_losses.png,table1_final.md,table1_final.json,table1_best.md,table1_best.json,metrics.json,quality.md,quality.json} docs/results/
