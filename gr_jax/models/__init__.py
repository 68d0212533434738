"""Depth models: the Flax DepthNet, parameter groups, checkpoints, inference and pretraining."""

from gr_jax.models.checkpoint import TrainState
from gr_jax.models.depth_model import DEFAULT_MODEL, DepthModel, DepthNetwork, FlaxDepthNetwork
from gr_jax.models.groups import freeze, param_group_labels
from gr_jax.models.network import DepthNet, DepthNetConfig, disp_to_depth

__all__ = [
    "DEFAULT_MODEL",
    "DepthModel",
    "DepthNet",
    "DepthNetConfig",
    "DepthNetwork",
    "FlaxDepthNetwork",
    "TrainState",
    "disp_to_depth",
    "freeze",
    "param_group_labels",
]
