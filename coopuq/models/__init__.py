"""Occupancy predictors: the SOGMP++ backbone and its cooperative variants."""

from coopuq.models.convlstm import ConvLSTMCell, LSTMState
from coopuq.models.cooperative import AGGREGATES, FUSIONS, SUPPORTED, CooperativePredictor
from coopuq.models.sogmp import PredictorConfig, RolloutState, SOGMPPredictor
from coopuq.models.warp import warp_to_ego

__all__ = [
    "AGGREGATES",
    "FUSIONS",
    "SUPPORTED",
    "ConvLSTMCell",
    "CooperativePredictor",
    "LSTMState",
    "PredictorConfig",
    "RolloutState",
    "SOGMPPredictor",
    "warp_to_ego",
]
