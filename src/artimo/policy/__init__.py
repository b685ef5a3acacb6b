"""Features, dataset preparation, generators and discriminator, training, metrics, the run-time
controller and ONNX export."""

from artimo.policy.dataset import PreparedDataset, load_dataset, save_dataset
from artimo.policy.layout import Block, Layout, Side
from artimo.policy.normalization import Normalization

__all__ = ["Block", "Layout", "Side", "Normalization", "PreparedDataset", "load_dataset", "save_dataset"]
from artimo.policy.evaluate import EvalReference, EvaluateConfig, evaluate_checkpoint, evaluate_run, write_report
from artimo.policy.metrics import MetricError, dtw_batch, l2_batch, mivo, mmd, mmd2

__all__ += ["EvalReference", "EvaluateConfig", "evaluate_checkpoint", "evaluate_run", "write_report"]
__all__ += ["MetricError", "dtw_batch", "l2_batch", "mivo", "mmd", "mmd2"]
