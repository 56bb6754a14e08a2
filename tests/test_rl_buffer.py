"""Recurrent chunks of a rollout (MAPPO's recurrent generator), checked row by row."""

import pytest
import torch

from coopuq.rl.buffer import RolloutBuffer


def filled(steps=8, agents=3, hidden=4):
    buf = RolloutBuffer(steps, agents, {"maps": (1, 2, 2), "ego": (4,)}, hidden, hidden)
    for t in range(steps):
        code = torch.arange(agents, dtype=torch.float32) + 100 * t  # row (t, n) holds 100t + n
        buf.add_observation(
            t,
            {
                "maps": code.reshape(-1, 1, 1, 1).expand(agents, 1, 2, 2),
                "ego": code[:, None].repeat(1, 4),
            },
            values=code,
            actor_hidden=code[:, None].repeat(1, hidden),
            critic_hidden=-code[:, None].repeat(1, hidden),
            valid=torch.ones(agents, dtype=torch.bool),
        )
    buf.advantages = buf.values.clone()
    buf.cost_advantages = buf.returns = buf.cost_returns = buf.values.clone()
    return buf


def test_every_row_appears_once_per_pass_in_contiguous_chunks_of_one_robot():
    buf = filled()
    seen = []
    for mb in buf.minibatches(chunk=4, count=3, generator=torch.Generator().manual_seed(0)):
        codes = mb.values  # (L, n)
        assert codes.shape[0] == 4
        for j in range(codes.shape[1]):
            column = codes[:, j]
            agent = int(column[0]) % 100
            first = int(column[0]) // 100
            assert first % 4 == 0  # chunks start at multiples of the chunk length
            assert column.tolist() == [100 * (first + k) + agent for k in range(4)]
            # the hidden state given to the chunk is the one stored at its first row
            assert mb.actor_hidden[j].tolist() == [float(column[0])] * 4
            assert mb.critic_hidden[j].tolist() == [-float(column[0])] * 4
            assert mb.obs["maps"][:, j, 0, 0, 0].tolist() == column.tolist()
            seen += column.tolist()
    assert sorted(seen) == sorted(buf.values.flatten().tolist())


def test_chunks_without_a_valid_row_are_left_out():
    buf = filled()  # 8 steps × 3 robots, chunks of 4: 6 chunks
    buf.valid[:, 1] = False  # robot 1 waits for its env's reset all rollout: 2 chunks
    buf.valid[4:, 2] = False  # robot 2 is done after its first chunk: 1 chunk
    buf.valid[7, 0] = False  # a partly valid chunk stays
    chunks = [
        (int(column[0]) // 100, int(column[0]) % 100)
        for mb in buf.minibatches(chunk=4, count=2, generator=torch.Generator().manual_seed(1))
        for column in mb.values.T
    ]
    assert sorted(chunks) == [(0, 0), (0, 2), (4, 0)]
    buf.valid[:] = False
    assert list(buf.minibatches(chunk=4, count=2)) == []


def test_maps_are_stored_at_half_precision_and_returned_as_float32():
    buf = filled()
    assert buf.obs["maps"].dtype == torch.float16
    mb = next(buf.minibatches(chunk=4, count=1))
    assert mb.obs["maps"].dtype == torch.float32


def test_a_rollout_that_is_not_a_multiple_of_the_chunk_is_refused():
    with pytest.raises(
        ValueError, match=r"rl.rollout \(8\) must be a multiple of algo.chunk \(3\)"
    ):
        next(filled().minibatches(chunk=3, count=1))


def test_next_values_shift_by_one_row_and_end_with_the_bootstrap():
    buf = filled(steps=3, agents=2)
    last = torch.tensor([7.0, 8.0])
    nxt = buf.next_values(buf.values, last)
    assert nxt.tolist() == [[100.0, 101.0], [200.0, 201.0], [7.0, 8.0]]
