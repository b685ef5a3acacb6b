#!/usr/bin/env bash
# The exact commands behind docs/results/README.md (a SHORT CPU run: see the README for what it is).
# Usage: docs/results/reproduce.sh [WORK_DIR]   (default /tmp/artimo_eval5; nothing derived from the
# licensed data is written into the repository except the figures and tables copied at the end).
set -euo pipefail
WORK=${1:-/tmp/artimo_eval5}
mkdir -p "$WORK"

# 1. the prepared dataset (same split for every model: validation_fraction 0.1, seed 0, by take).
artimo prepare ../shared/data/bandai-namco-2 --out "$WORK/bandai.npz"

# 2. five models, 6 "epochs" each of 102,400 samples (800 steps of batch 128; 1,600 of batch 64 for
#    moe), i.e. 614,400 samples = 2.5 passes over the 242,566 training samples (the paper: 100
#    passes). The four GANs: the paper's BCE and learning rates plus the L1 reconstruction term of
#    weight 10 (with pure BCE and D lr 1e-5 the GANs' outputs run away on this data: see the README).
#    The report's runs were started with --epochs 10 and stopped after their 6th checkpoint (same
#    result as --epochs 6: the data order of each epoch comes from [seed, epoch], there is no
#    learning-rate schedule); two runs at a time, one torch thread each, on the shared 2-core CPU.
for model in transformer moe lmni hybrid; do
  steps=800; [ "$model" = moe ] && steps=1600
  artimo train --model "$model" --data "$WORK/bandai.npz" --out "$WORK/runs/$model" \
    --epochs 6 --max-steps "$steps" --threads 1 --recon-weight 10 --no-progress
done
artimo train --model regression --data "$WORK/bandai.npz" --out "$WORK/runs/regression" \
  --epochs 6 --max-steps 800 --threads 1 --no-progress

# 3a. the style classifier, trained on the real training-split windows of the same data
python - "$WORK" <<'PY'
import sys
from artimo.policy.data.dataset import load_dataset
from artimo.policy.evaluation.style_classifier import StyleClassifier
clf = StyleClassifier.fit(load_dataset(f"{sys.argv[1]}/bandai.npz"))
clf.save(f"{sys.argv[1]}/style_classifier.safetensors")
print(clf.report)
PY

# 3b. per-epoch metrics, Figure 6, Figure A1, Table 1, and the teacher-forced clip measures of each
#     last checkpoint
artimo evaluate "$WORK"/runs/{transformer,moe,lmni,hybrid,regression} \
  --data "$WORK/bandai.npz" --out "$WORK/report" --max-samples 2000 \
  --quality --clips 7 --clip-seconds 60 --seeds 2 --no-style-requests --style-classifier "$WORK/style_classifier.safetensors"

# 3c. autoregressive rollouts through the run-time controller: 60 s walking forward in every style and
#     in three 50/50 mixes, 2 seeds, for each run's last checkpoint and the shipped model
python docs/results/rollouts.py "$WORK" 60
cp "$WORK/rollouts.json" docs/results/

# 3d. style fidelity of the shipped model on the validation takes (gait z-scores, pose MMD to every real
#     style, the 21 style mixes; the same function as the style section of `artimo evaluate --quality`,
#     which the command of 3b now runs for each of the five runs too, unless --no-style-fidelity)
python benchmarks/style_fidelity.py --data "$WORK/bandai.npz"

# 4. copy the report (not the style classifier weights) into the repository
cp "$WORK"/report/{figure6_metrics.png,figureA1_losses.png,table1_final.md,table1_final.json,table1_best.md,table1_best.json,metrics.json,quality.md,quality.json} docs/results/

# record_demo.png: the main job (artimo record on its defaults) as a filmstrip
MUJOCO_GL=egl python docs/results/record_filmstrip.py --out docs/results/record_demo.png
