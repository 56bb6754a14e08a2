"""Occupancy predictors: the SOGMP++ backbone, its cooperative variants and persistence."""

from coopuq.models.convlstm import ConvLSTMCell, LSTMState
from coopuq.models.cooperative import (
    AGGREGATES,
    FUSIONS,
    SUPPORTED,
    CooperativePredictor,
    fuse_forecasts,
)
from coopuq.models.persistence import PERSISTENCE_MODES, PersistencePredictor
from coopuq.models.sogmp import DECODERS, PredictorConfig, RolloutState, SOGMPPredictor
from coopuq.models.static_maps import STATIC_MAPS
from coopuq.models.warp import warp_to_ego

__all__ = [
    "AGGREGATES",
    "DECODERS",
    "FUSIONS",
    "PERSISTENCE_MODES",
    "STATIC_MAPS",
    "SUPPORTED",
    "ConvLSTMCell",
    "CooperativePredictor",
    "LSTMState",
    "PersistencePredictor",
    "PredictorConfig",
    "RolloutState",
    "SOGMPPredictor",
    "fuse_forecasts",
    "warp_to_ego",
]
