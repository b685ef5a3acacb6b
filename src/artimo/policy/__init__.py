"""Features, dataset preparation, generators and discriminator, training, metrics, the run-time
controller and ONNX export."""

from artimo.policy.dataset import PreparedDataset, load_dataset, save_dataset
from artimo.policy.layout import Block, Layout, Side
from artimo.policy.normalization import Normalization

__all__ = ["Block", "Layout", "Side", "Normalization", "PreparedDataset", "load_dataset", "save_dataset"]
