"""Tests for the policy network (coopuq.models.policy and its parts): the graph attention's
order invariance and masking, hidden-state resets, recurrent chunks against stepping, the
Gaussian head against torch.distributions, the map encoder against a frame-by-frame
ConvLSTMCell, shapes per preset, config errors and a weights-only round trip."""

from __future__ import annotations

import io

import numpy as np
import pytest
import torch

from coopuq.models import (
    Actor,
    ConvLSTMCell,
    Critic,
    MapEncoder,
    NeighbourAttention,
    PolicyNetConfig,
    RecurrentTrunk,
    parameter_count,
)
from coopuq.models.graph_attention import NEGATIVE_SLOPE

# Small grids keep the suite fast: three halvings of 16 leave the ConvLSTM a 2 × 2 grid.
SMALL = PolicyNetConfig.smoke(map_size=16, map_frames=3)
K = 3


@pytest.fixture(autouse=True)
def one_thread():
    """These nets are tiny: one thread is faster than two, and far faster than two threads on
    cores that other processes share (OpenMP barriers then wait on descheduled threads)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def observation(cfg: PolicyNetConfig, *lead: int, seed: int = 0, present=None) -> dict:
    g = torch.Generator().manual_seed(seed)
    s = cfg.map_size
    mask = (torch.rand(*lead, K, generator=g) < 0.6).float() if present is None else present
    return {
        "maps": torch.rand(*lead, cfg.map_frames, cfg.map_channels, s, s, generator=g),
        "ego": torch.randn(*lead, cfg.ego_dim, generator=g) * 3,
        "neighbors": torch.randn(*lead, K, cfg.neighbor_dim, generator=g) * 2,
        "neighbor_mask": mask,
    }


def seeded(cls, *args, seed=0):
    torch.manual_seed(seed)
    return cls(*args)


# --- graph attention -------------------------------------------------------------------------


def attention_by_hand(layer: NeighbourAttention, ego, neighbors, mask) -> np.ndarray:
    """GATv2 in float64 numpy from the layer's weights, one robot and head at a time."""
    w = {k: v.detach().double().numpy() for k, v in layer.state_dict().items()}
    heads, d = layer.heads, layer.head_dim
    ego, neighbors, mask = (t.double().numpy() for t in (ego, neighbors, mask))
    out = np.zeros((ego.shape[0], heads * d))
    for b in range(ego.shape[0]):
        present = np.flatnonzero(mask[b])
        if not len(present):
            continue
        query = w["target.weight"] @ ego[b]
        emb = np.maximum(neighbors[b, present] @ w["embed.weight"].T + w["embed.bias"], 0)
        messages = emb @ w["source.weight"].T + w["source.bias"]  # (present, hidden)
        for h in range(heads):
            part = slice(h * d, (h + 1) * d)
            pre = query[part] + messages[:, part]
            scores = np.where(pre > 0, pre, NEGATIVE_SLOPE * pre) @ w["attention"][h]
            alpha = np.exp(scores - scores.max())
            out[b, part] = (alpha / alpha.sum()) @ messages[:, part]
    return out


def test_attention_matches_the_gatv2_formula_by_hand():
    layer = seeded(NeighbourAttention, 5, 8, 12, 3)
    g = torch.Generator().manual_seed(1)
    ego, nb = torch.randn(6, 5, generator=g), torch.randn(6, 4, 8, generator=g)
    mask = torch.tensor([[1, 1, 1, 1], [1, 0, 1, 0], [0, 0, 0, 1], [0, 0, 0, 0], [1, 1, 0, 0]])
    mask = torch.cat([mask, torch.ones(1, 4, dtype=mask.dtype)]).float()  # 6 robots
    with torch.no_grad():
        got = layer(ego, nb, mask)
    np.testing.assert_allclose(got.numpy(), attention_by_hand(layer, ego, nb, mask), atol=1e-5)


def test_attention_is_invariant_to_neighbour_order():
    layer = seeded(NeighbourAttention, 5, 8, 12, 3)
    g = torch.Generator().manual_seed(2)
    ego, nb = torch.randn(16, 5, generator=g), torch.randn(16, 5, 8, generator=g)
    mask = (torch.rand(16, 5, generator=g) < 0.6).float()
    out = layer(ego, nb, mask)
    for seed in range(3):
        perm = torch.randperm(5, generator=torch.Generator().manual_seed(seed))
        torch.testing.assert_close(layer(ego, nb[:, perm], mask[:, perm]), out, atol=1e-6, rtol=0)
    # and the check can fail: permuting the features alone changes the output
    perm = torch.tensor([1, 2, 3, 4, 0])
    assert not torch.allclose(layer(ego, nb[:, perm], mask), out, atol=1e-4)


def test_masked_neighbours_do_not_reach_the_output():
    layer = seeded(NeighbourAttention, 5, 8, 12, 3)
    g = torch.Generator().manual_seed(3)
    ego, nb = torch.randn(8, 5, generator=g), torch.randn(8, 3, 8, generator=g)
    mask = torch.tensor([[1.0, 1.0, 0.0]]).expand(8, 3)
    out = layer(ego, nb, mask)
    changed = nb.clone()
    changed[:, 2] = torch.randn(8, 8, generator=g) * 100
    torch.testing.assert_close(layer(ego, changed, mask), out, atol=0, rtol=0)
    changed[:, 2] = float("nan")  # padding holding garbage
    torch.testing.assert_close(layer(ego, changed, mask), out, atol=0, rtol=0)
    changed = nb.clone()
    changed[:, 1] += 1.0  # a present neighbour does reach it
    assert not torch.allclose(layer(ego, changed, mask), out)


def test_no_neighbour_gives_exactly_zero_and_finite_gradients():
    layer = seeded(NeighbourAttention, 5, 8, 12, 3)
    ego = torch.randn(4, 5, requires_grad=True)
    nb = torch.randn(4, 3, 8, requires_grad=True)
    out = layer(ego, nb, torch.zeros(4, 3))
    assert torch.equal(out, torch.zeros(4, 12))
    (out.sum() + (out**2).sum()).backward()
    grads = [ego.grad, nb.grad] + [p.grad for p in layer.parameters()]
    assert all(gr is not None and torch.isfinite(gr).all() for gr in grads)
    empty = layer(ego, torch.zeros(4, 0, 8), torch.zeros(4, 0))  # K = 0 too
    assert torch.equal(empty, torch.zeros(4, 12))


# --- the map encoder and the recurrent trunk -------------------------------------------------


def test_map_encoder_equals_the_convlstm_cell_frame_by_frame():
    cfg = SMALL
    encoder = seeded(Actor, cfg).trunk.maps
    maps = observation(cfg, 5)["maps"]

    def block_max(frames, p):  # max over p × p blocks, in numpy
        b, c, s, _ = frames.shape
        blocks = frames.numpy().reshape(b, c, s // p, p, s // p, p)
        return torch.from_numpy(blocks.max(axis=(3, 5)))

    def reference(maps):
        state = None
        for t in range(maps.shape[1]):
            frames = block_max(maps[:, t], encoder.input_pool)
            state = encoder.lstm(encoder.convs(frames), state)
        return torch.relu(encoder.project(state.h.flatten(1)))

    with torch.no_grad():
        want = reference(maps)
        torch.testing.assert_close(encoder(maps), want, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(encoder(maps), want, atol=1e-6, rtol=1e-5)  # channels_last
    assert isinstance(encoder, MapEncoder) and isinstance(encoder.lstm, ConvLSTMCell)
    assert encoder.input_pool == 4  # the smoke preset pools, so the block max is exercised


def test_maps_pooled_once_at_collection_give_the_same_outputs_and_gradients():
    trunk = seeded(RecurrentTrunk, SMALL)
    obs = observation(SMALL, 3, 4, seed=7)
    b, t, c, s, _ = obs["maps"].flatten(0, 1).shape
    p = SMALL.input_pool
    blocks = obs["maps"].numpy().reshape(3, 4, t, c, s // p, p, s // p, p)
    pooled = trunk.pool_maps(obs)
    np.testing.assert_array_equal(pooled["maps"].numpy(), blocks.max(axis=(5, 7)))  # numpy
    assert pooled["ego"] is obs["ego"]

    def run(inputs):
        trunk.zero_grad()
        features, _ = trunk.forward_sequence(inputs, torch.zeros(4, 16), torch.zeros(3, 4).bool())
        features.square().sum().backward()
        return features.detach(), [q.grad.clone() for q in trunk.parameters()]

    full, full_grads = run(obs)
    small, small_grads = run(pooled)
    torch.testing.assert_close(small, full, atol=1e-6, rtol=1e-5)
    for g_small, g_full in zip(small_grads, full_grads, strict=True):
        torch.testing.assert_close(g_small, g_full, atol=1e-5, rtol=1e-4)


def test_a_new_episode_ignores_the_hidden_state_it_was_given():
    trunk = seeded(RecurrentTrunk, SMALL)
    obs = observation(SMALL, 4)
    start = torch.tensor([True, False, True, False])
    h1, h2 = torch.randn(4, 16), torch.randn(4, 16)
    h2[0] = float("nan")  # even a NaN in a reset row is dropped
    with torch.no_grad():
        f1, n1 = trunk(obs, h1, start)
        f2, n2 = trunk(obs, h2, start)
        f0, _ = trunk(obs, torch.zeros(4, 16), torch.zeros(4, dtype=torch.bool))
    torch.testing.assert_close(f1[start], f2[start], atol=0, rtol=0)
    torch.testing.assert_close(n1[start], n2[start], atol=0, rtol=0)
    torch.testing.assert_close(f1[start], f0[start], atol=0, rtol=0)  # as from a zero state
    assert not torch.allclose(f1[~start], f2[~start])  # the others do carry their state


def test_a_chunk_equals_stepping_it():
    L, N = 6, 5
    trunk = seeded(RecurrentTrunk, SMALL)
    obs = observation(SMALL, L, N, seed=4)
    starts = torch.rand(L, N, generator=torch.Generator().manual_seed(5)) < 0.3
    hidden0 = torch.randn(N, 16)
    with torch.no_grad():
        features, last = trunk.forward_sequence(obs, hidden0, starts)
        hidden, stepped = hidden0, []
        for t in range(L):
            f, hidden = trunk({k: v[t] for k, v in obs.items()}, hidden, starts[t])
            stepped.append(f)
    assert features.shape == (L, N, 16) and last.shape == (N, 16)
    torch.testing.assert_close(features, torch.stack(stepped), atol=1e-6, rtol=0)
    torch.testing.assert_close(last, hidden, atol=1e-6, rtol=0)


def test_a_bad_observation_is_named_in_one_line():
    trunk = seeded(RecurrentTrunk, SMALL)
    obs = observation(SMALL, 2)
    hidden, start = torch.zeros(2, 16), torch.zeros(2, dtype=torch.bool)
    for key, value in {
        "maps": obs["maps"][:, :, :1],
        "ego": obs["ego"][:, :3],
        "neighbor_mask": obs["neighbor_mask"][:, :2],
    }.items():
        with pytest.raises(ValueError, match=f"^observation {key} has shape") as err:
            trunk({**obs, key: value}, hidden, start)
        assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="lacks neighbor_mask"):
        trunk({k: v for k, v in obs.items() if k != "neighbor_mask"}, hidden, start)


# --- the Gaussian head and the critics -------------------------------------------------------


def test_log_prob_and_entropy_match_torch_distributions():
    actor = seeded(Actor, SMALL)
    with torch.no_grad():
        actor.log_std.copy_(torch.tensor([-0.7, 0.3]))
    L, N = 4, 3
    obs, starts = observation(SMALL, L, N, seed=6), torch.zeros(L, N, dtype=torch.bool)
    starts[0] = True
    actions = torch.randn(L, N, 2)
    hidden0 = actor.initial_hidden(N)
    with torch.no_grad():
        log_prob, entropy = actor.evaluate(obs, hidden0, starts, actions)
        mean = actor.mean(actor.trunk.forward_sequence(obs, hidden0, starts)[0])
    normal = torch.distributions.Normal(mean, torch.tensor([-0.7, 0.3]).exp())
    assert log_prob.shape == entropy.shape == (L, N)
    torch.testing.assert_close(log_prob, normal.log_prob(actions).sum(-1), atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(entropy, normal.entropy().sum(-1), atol=1e-6, rtol=1e-6)


def test_act_samples_from_the_head_and_is_reproducible():
    actor = seeded(Actor, SMALL)
    obs, hidden = observation(SMALL, 64, seed=7), actor.initial_hidden(64)
    start = torch.ones(64, dtype=torch.bool)
    with torch.no_grad():
        a1, lp1, h1 = actor.act(obs, hidden, start, generator=torch.Generator().manual_seed(9))
        a2, lp2, _ = actor.act(obs, hidden, start, generator=torch.Generator().manual_seed(9))
        mean, lp_mean, _ = actor.act(obs, hidden, start, deterministic=True)
    assert a1.shape == (64, 2) and lp1.shape == (64,) and h1.shape == (64, 16)
    assert torch.equal(a1, a2) and torch.equal(lp1, lp2)
    noise = a1 - mean  # σ = exp(0) = 1 at init: the draws are standard normal around the mean
    assert abs(noise.std().item() - 1.0) < 0.2 and abs(noise.mean().item()) < 0.2
    normal = torch.distributions.Normal(mean, torch.ones(2))
    torch.testing.assert_close(lp1, normal.log_prob(a1).sum(-1), atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(lp_mean, normal.log_prob(mean).sum(-1), atol=1e-5, rtol=1e-5)


def test_mappo_initialisation():
    actor = seeded(Actor, SMALL)
    critic = seeded(Critic, SMALL, ("reward", "cost"))

    def gram(w):
        w = w.flatten(1)
        return w @ w.T if w.shape[0] <= w.shape[1] else w.T @ w

    eye = torch.eye
    torch.testing.assert_close(gram(actor.mean.weight), 1e-4 * eye(2), atol=1e-7, rtol=0)
    torch.testing.assert_close(gram(critic.heads["cost"].weight), eye(1), atol=1e-5, rtol=0)
    fusion = actor.trunk.fusion[0].weight
    torch.testing.assert_close(gram(fusion), 2 * eye(min(fusion.shape)), atol=1e-5, rtol=0)
    assert torch.equal(actor.trunk.fusion[0].bias, torch.zeros_like(actor.trunk.fusion[0].bias))
    lstm = actor.trunk.maps.lstm.conv.weight
    torch.testing.assert_close(gram(lstm), eye(min(lstm.flatten(1).shape)), atol=1e-5, rtol=0)


def test_critic_heads_and_sequences():
    critic = seeded(Critic, SMALL, ("reward", "cost"))
    obs = observation(SMALL, 3, 2, seed=8)
    starts = torch.zeros(3, 2, dtype=torch.bool)
    with torch.no_grad():
        values, last = critic.values_sequence(obs, critic.initial_hidden(2), starts)
        step, _ = critic.values(
            {k: v[0] for k, v in obs.items()}, critic.initial_hidden(2), starts[0]
        )
    assert set(values) == {"reward", "cost"} and values["cost"].shape == (3, 2)
    torch.testing.assert_close(step["reward"], values["reward"][0], atol=1e-6, rtol=0)
    assert not torch.allclose(values["reward"], values["cost"])  # one head each
    for bad in [(), ("reward", "reward"), ("return",)]:
        with pytest.raises(ValueError, match="critic heads"):
            Critic(SMALL, bad)


@pytest.mark.parametrize("preset", ["smoke", "demo", "paper"])
def test_shapes_for_each_preset(preset):
    cfg = getattr(PolicyNetConfig, preset)(map_frames=2)  # the preset's widths, fewer frames
    actor, critic = seeded(Actor, cfg), seeded(Critic, cfg, ("reward", "cost"))
    H = cfg.gru_hidden
    obs, start = observation(cfg, 2), torch.tensor([True, False])
    with torch.no_grad():
        action, log_prob, hidden = actor.act(obs, actor.initial_hidden(2), start)
        values, _ = critic.values(obs, critic.initial_hidden(2), start)
    assert action.shape == (2, 2) and log_prob.shape == (2,) and hidden.shape == (2, H)
    assert {k: v.shape for k, v in values.items()} == {"reward": (2,), "cost": (2,)}
    seq = observation(cfg, 2, 1)
    with torch.no_grad():
        log_prob, entropy = actor.evaluate(
            seq, actor.initial_hidden(1), torch.ones(2, 1, dtype=torch.bool), torch.zeros(2, 1, 2)
        )
    assert log_prob.shape == entropy.shape == (2, 1)
    assert parameter_count(actor) == sum(p.numel() for p in actor.parameters()) > 0
    assert all(torch.isfinite(p).all() for p in actor.parameters())


# --- config and persistence ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("map_frames", 0),
        ("map_channels", 1.5),
        ("lstm_hidden", True),
        ("gru_hidden", -1),
        ("conv_kernel", 1),
        ("conv_channels", ()),
        ("conv_channels", (4, 0)),
        ("conv_channels", [4, "8"]),
        ("map_size", 60),
        ("gat_hidden", 10),
        ("init_log_std", float("nan")),
        ("init_log_std", "0"),
        ("channels_last", "yes"),
    ],
)
def test_bad_config_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=rf"^net\.{field} ") as err:
        PolicyNetConfig.demo(**{field: value, "gat_heads": 4})
    assert "\n" not in str(err.value)


def test_lists_from_hydra_become_tuples():
    assert PolicyNetConfig(conv_channels=[16, 32]) == PolicyNetConfig()
    assert hash(PolicyNetConfig.demo(conv_channels=[8])) == hash(PolicyNetConfig.demo())


def test_weights_only_round_trip_reproduces_the_outputs():
    actor, critic = seeded(Actor, SMALL, seed=1), seeded(Critic, SMALL, ("reward", "cost"), seed=1)
    obs, start = observation(SMALL, 3, seed=9), torch.tensor([True, False, True])
    hidden = torch.randn(3, 16)
    buffer = io.BytesIO()
    torch.save({"actor": actor.state_dict(), "critic": critic.state_dict()}, buffer)
    buffer.seek(0)
    state = torch.load(buffer, weights_only=True)
    actor2, critic2 = (
        seeded(Actor, SMALL, seed=2),
        seeded(Critic, SMALL, ("reward", "cost"), seed=2),
    )
    with torch.no_grad():
        before = actor2.act(obs, hidden, start, deterministic=True)[0]
        actor2.load_state_dict(state["actor"])
        critic2.load_state_dict(state["critic"])
        want = actor.act(obs, hidden, start, generator=torch.Generator().manual_seed(3))
        got = actor2.act(obs, hidden, start, generator=torch.Generator().manual_seed(3))
        values, values2 = (
            critic.values(obs, hidden, start)[0],
            critic2.values(obs, hidden, start)[0],
        )
    assert not torch.allclose(before, want[0])  # a differently seeded net differs
    for a, b in zip(want, got, strict=True):
        assert torch.equal(a, b)
    assert all(torch.equal(values[k], values2[k]) for k in values)
