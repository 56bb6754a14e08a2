"""Occupancy predictors (the SOGMP++ backbone, its cooperative variants and persistence) and
the policy network of the navigation policies."""

from coopuq.models.convlstm import ConvLSTMCell, LSTMState
from coopuq.models.cooperative import (
    AGGREGATES,
    FUSIONS,
    SUPPORTED,
    CooperativePredictor,
    fuse_forecasts,
)
from coopuq.models.graph_attention import NeighbourAttention
from coopuq.models.map_encoder import MapEncoder
from coopuq.models.persistence import PERSISTENCE_MODES, PersistencePredictor
from coopuq.models.policy import (
    Actor,
    Critic,
    PolicyNetConfig,
    RecurrentTrunk,
    parameter_count,
)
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
    "Actor",
    "ConvLSTMCell",
    "CooperativePredictor",
    "Critic",
    "LSTMState",
    "MapEncoder",
    "NeighbourAttention",
    "PersistencePredictor",
    "PolicyNetConfig",
    "PredictorConfig",
    "RecurrentTrunk",
    "RolloutState",
    "SOGMPPredictor",
    "fuse_forecasts",
    "parameter_count",
    "warp_to_ego",
]
