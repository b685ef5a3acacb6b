"""Autoregressive controller rollouts of each run's last checkpoint, for docs/results/README.md.

    python docs/results/rollouts.py WORK_DIR SECONDS     # writes WORK_DIR/rollouts.json

Each model walks forward (stick (0, 1), style "normal") for SECONDS through the run-time controller
(artimo.policy.controller), starting from frame 0 of a real take, with two latent seeds.
"""

import sys
import time
from pathlib import Path

from artimo.atomic import atomic_write_json
from artimo.motion import get_profile, read_bvh
from artimo.policy.character import Character
from artimo.policy.checkpoint import load_generator
from artimo.policy.clip_evaluation import rollout_quality
from artimo.policy.evaluate import select_checkpoints
from artimo.policy.style_classifier import StyleClassifier

work = Path(sys.argv[1])
seconds = float(sys.argv[2]) if len(sys.argv) > 2 else 10.0
take = "dataset-2_walk_normal_001.bvh"
ch = Character.from_motion(read_bvh(f"../shared/data/bandai-namco-2/data/{take}"), get_profile("bandai"))
clf = StyleClassifier.load(work / "style_classifier.safetensors")
out = {"character": f"{take} frame 0", "seconds": seconds, "control": "stick (0, 1) walk, style normal", "runs": {}}
for name in ("transformer", "moe", "lmni", "hybrid", "regression"):
    epoch, path = select_checkpoints(work / "runs" / name, 1)[-1]
    g, lay, norm = load_generator(path)
    t = time.time()
    out["runs"][f"{name} ep {epoch}"] = rollout_quality(g, norm, lay, ch, seconds, ("normal",), 2, clf)
    print(name, round(time.time() - t, 1), "s", flush=True)
    atomic_write_json(work / "rollouts.json", out)
