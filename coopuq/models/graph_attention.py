"""Graph attention over the neighbouring robots (§IV-C): the ego attends over its neighbours.

The communication graph of one robot is a star: the ego node and the K nearest neighbours it
hears (`neighbor_mask`, the env's neighbour rule). One GAT layer (Veličković et al., 2018) in
the GATv2 form (Brody et al., 2022), where the nonlinearity sits before the attention vector
so that the ranking of neighbours can depend on the ego:

    e_j = aᵀ LeakyReLU(W_t h_ego + W_s h_j),   α_j = softmax_j over present neighbours (e_j),
    out = ‖_heads Σ_j α_j W_s h_j,

per head, the heads concatenated. h_ego is the ego's own embedding, h_j = ReLU(W_n x_j) the
embedding of neighbour j's 8 features (relative position, cos/sin Δθ, velocity, goal; all in
the ego frame). There is no self-loop: the ego's state reaches the policy through its own MLP,
so with no neighbour present the output is exactly zero (not a softmax over nothing, not NaN),
and a sum over j makes the layer invariant to the order of the neighbours.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn
from torch.nn import functional as F

NEGATIVE_SLOPE = 0.2  # GAT's LeakyReLU slope


def masked_softmax(scores: Tensor, present: Tensor, dim: int) -> Tensor:
    """Softmax of `scores` over `dim` among the entries where `present` is True; absent
    entries get weight exactly 0, and a slice with none present is all zeros (no NaN, forward
    or backward).

    scores: (..., K, ...) float; present: bool, broadcastable to scores.
    """
    floor = torch.finfo(scores.dtype).min
    filled = torch.where(present, scores, torch.full_like(scores, floor))
    weights = torch.softmax(filled, dim=dim)
    # exp(floor − max) underflows to exactly 0 beside any present entry; with none present the
    # softmax is uniform over the floors and the mask zeroes it.
    return torch.where(present, weights, torch.zeros_like(weights))


class NeighbourAttention(nn.Module):
    """One multi-head GATv2 layer from the ego node to its neighbours (module docstring).

    forward(ego_embedding (B, ego_dim), neighbors (B, K, neighbor_dim), neighbor_mask (B, K)
    float 1/0 or bool) → (B, hidden). `hidden` is split over `heads` (it must divide).
    """

    def __init__(self, ego_dim: int, neighbor_dim: int, hidden: int, heads: int):
        super().__init__()
        if hidden % heads:
            raise ValueError(f"hidden ({hidden}) must be a multiple of heads ({heads})")
        self.heads, self.head_dim = heads, hidden // heads
        self.embed = nn.Linear(neighbor_dim, hidden)  # W_n
        self.source = nn.Linear(hidden, hidden)  # W_s: the neighbour's message and its key
        self.target = nn.Linear(ego_dim, hidden, bias=False)  # W_t: the ego's query
        self.attention = nn.Parameter(torch.empty(heads, self.head_dim))  # a, one per head
        nn.init.xavier_uniform_(self.attention)

    def forward(self, ego_embedding: Tensor, neighbors: Tensor, neighbor_mask: Tensor) -> Tensor:
        b, k, _ = neighbors.shape
        present = neighbor_mask > 0.5 if neighbor_mask.dtype != torch.bool else neighbor_mask
        # A padded row never reaches the output, even if it holds garbage (inf, NaN).
        features = torch.where(present[..., None], neighbors, torch.zeros_like(neighbors))
        messages = self.source(torch.relu(self.embed(features)))  # (B, K, hidden)
        messages = messages.view(b, k, self.heads, self.head_dim)
        query = self.target(ego_embedding).view(b, 1, self.heads, self.head_dim)
        hidden = F.leaky_relu(query + messages, NEGATIVE_SLOPE)
        scores = (hidden * self.attention).sum(-1)  # (B, K, heads)
        weights = masked_softmax(scores, present[..., None], dim=1)
        out = (weights[..., None] * messages).sum(1)  # (B, heads, head_dim)
        return out.reshape(b, self.heads * self.head_dim)
