"""TorchRL environments."""

from .config import EffectsConfig, PointToPointConfig, RewardConfig
from .point_to_point import REWARD_TERM_NAMES, PointToPointEnv

__all__ = ["PointToPointEnv", "PointToPointConfig", "RewardConfig", "EffectsConfig", "REWARD_TERM_NAMES"]
