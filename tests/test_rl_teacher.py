"""The warm start (coopuq.rl.teacher): labels are the teacher's actions on the states the
student drove into, a student cloned from a fixed teacher reaches it, and a critic that
shares the actor's map encoder gets that encoder's gradient from both losses."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import replace

import numpy as np
import pytest
import torch

from coopuq.models.policy import PolicyNetConfig
from coopuq.perception.config import WindowConfig
from coopuq.rl import teacher as teacher_module
from coopuq.rl.config import AlgoConfig, RLConfig
from coopuq.rl.cost import CostConfig
from coopuq.rl.observations import ObservationConfig
from coopuq.rl.progress import EpisodeTracker
from coopuq.rl.teacher import TeacherConfig, bc_loss, collect_round, warm_start
from coopuq.rl.train import PolicySetup, make_networks, ppo_update
from coopuq.sim.scenarios import load_scenario

pytestmark = pytest.mark.usefixtures("one_torch_thread")
SPEED = 0.5


class TowardsGoal:
    """A fixed teacher: SPEED m/s straight at the goal, in the robot frame."""

    def reset(self, env) -> None:
        self.resets = getattr(self, "resets", 0) + 1

    def __call__(self, env) -> dict:
        w, out = env.world, {}
        for agent in env.agents:
            i = env.possible_agents.index(agent)
            x, y, theta = w.robot_pose[i]
            d = w.robot_goal[i] - (x, y)
            c, s = np.cos(theta), np.sin(theta)
            local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
            out[agent] = (SPEED * local / max(np.linalg.norm(local), 1e-9)).astype(np.float32)
        return out


def setup(rounds=2, rollout=10, **teacher) -> PolicySetup:
    env = load_scenario("train", max_steps=30, num_pedestrians=[2, 3])
    window = WindowConfig(fusion="none")
    net = PolicyNetConfig.smoke(map_frames=window.past, map_channels=1, share_encoder=True)
    cfg = TeacherConfig(name="navmesh", rounds=rounds, rollout=rollout, **teacher)
    rl = RLConfig(num_envs=2, rollout=10, total_env_steps=20, decision_interval=2, teacher=cfg)
    algo = AlgoConfig(epochs=1, minibatches=1, chunk=5)
    obs = ObservationConfig(obs="perception")
    return PolicySetup(env, window, obs, net, algo, CostConfig(), rl, "none", "none")


@pytest.fixture
def fixed_teacher(monkeypatch):
    monkeypatch.setattr(teacher_module, "make_teacher", lambda name: TowardsGoal())


def test_labels_are_the_teachers_actions_on_the_states_the_student_drove_into(fixed_teacher):
    s = setup(mix=0.0)  # round 1 is the student's alone
    actor, _ = make_networks(s.net)
    buffer = collect_round(actor, s, s.env, None, 1, EpisodeTracker(2, 3), defaultdict(float))
    valid = buffer.valid
    goal = buffer.obs["ego"][..., :2][valid]  # the goal in the robot frame, as observed
    expected = SPEED * goal / goal.norm(dim=-1, keepdim=True)
    torch.testing.assert_close(buffer.actions[valid], expected, atol=1e-5, rtol=1e-4)
    assert (buffer.actions[~valid] == 0).all()
    # the student drove (round 1): its untrained mean is ~0, so the robots barely moved
    assert buffer.obs["ego"][-1, :, 2:][valid[-1]].abs().max() < SPEED


def test_a_student_cloned_from_a_fixed_teacher_reaches_it(fixed_teacher, tmp_path):
    s = setup(rounds=3, rollout=20, epochs=20, minibatches=2, lr=3e-3)
    actor, _ = make_networks(s.net)
    torch.manual_seed(0)
    check = collect_round(actor, s, s.env, None, 0, EpisodeTracker(2, 3), defaultdict(float))
    check.advantages = torch.zeros(check.valid.shape)
    before = float(np.mean([bc_loss(actor, mb).item() for mb in check.minibatches(5, 1)]))
    result = warm_start(actor, s, s.env, None, tmp_path, defaultdict(float))
    with torch.no_grad():
        after = float(np.mean([bc_loss(actor, mb).item() for mb in check.minibatches(5, 1)]))
    assert before > 0.2  # the untrained mean action is ~0: an error of about SPEED²
    assert after < 0.05 * before, (before, after)
    assert (tmp_path / "warm_start.csv").read_text().count("\n") == 1 + 3
    assert [row["teacher_share"] for row in result["rows"]] == [1.0, 0.5, 0.25]
    assert torch.allclose(actor.log_std, torch.full((2,), float(np.log(0.25))))


def test_the_teacher_needs_the_envs_in_this_process():
    s = setup()
    s = replace(s, rl=replace(s.rl, workers=1))
    actor, _ = make_networks(s.net)
    with pytest.raises(ValueError, match="needs rl.workers=0"):
        warm_start(actor, s, s.env, None, None, {})


def test_a_shared_encoder_gets_the_gradient_of_both_losses():
    net = PolicyNetConfig.smoke(map_frames=5, map_channels=1, share_encoder=True)
    torch.manual_seed(0)
    actor, critic = make_networks(net)
    assert critic.trunk.maps is actor.trunk.maps
    shared = {id(p) for p in actor.trunk.maps.parameters()}
    assert shared and not shared & {id(p) for p in critic.own_parameters()}
    obs = {
        "maps": torch.rand(4, 3, 5, 1, 16, 16),
        "ego": torch.randn(4, 3, 4),
        "neighbors": torch.randn(4, 3, 2, 8),
        "neighbor_mask": torch.ones(4, 3, 2),
    }
    h0, starts = torch.zeros(3, net.gru_hidden), torch.zeros(4, 3, dtype=torch.bool)

    def encoder_grad(use_actor: bool, use_critic: bool) -> list[torch.Tensor]:
        actor.zero_grad()
        critic.zero_grad()
        features = actor.trunk.map_features(obs, lead=2)
        loss = torch.zeros(())
        if use_actor:
            loss = loss + actor.mean_sequence(obs, h0, starts, features).square().sum()
        if use_critic:
            loss = loss + critic.values_sequence(obs, h0, starts, features)[0]["reward"].sum()
        loss.backward()
        return [p.grad.clone() for p in actor.trunk.maps.parameters()]

    a, c, both = encoder_grad(True, False), encoder_grad(False, True), encoder_grad(True, True)
    assert all(g.abs().sum() > 0 for g in c), "the critic's loss reaches the shared encoder"
    for ga, gc, gb in zip(a, c, both, strict=True):
        torch.testing.assert_close(gb, ga + gc)


def test_the_critics_warm_up_leaves_the_actor_and_its_encoder_alone(fixed_teacher):
    s = setup()
    actor, critic = make_networks(s.net)
    buffer = collect_round(actor, s, s.env, None, 0, EpisodeTracker(2, 3), defaultdict(float))
    for name in ("values", "cost_values", "advantages", "cost_advantages"):
        setattr(buffer, name, torch.zeros(buffer.valid.shape))
    buffer.returns = buffer.cost_returns = torch.ones(buffer.valid.shape)
    buffer.critic_hidden = torch.zeros_like(buffer.actor_hidden)
    opts = tuple(
        torch.optim.Adam(p, lr=1e-2) for p in (actor.parameters(), critic.own_parameters())
    )
    before_actor = {k: v.clone() for k, v in actor.state_dict().items()}
    before_critic = {k: v.clone() for k, v in critic.state_dict().items()}
    ppo_update(actor, critic, opts, buffer, s.algo, 0.0, 0, actor_too=False)
    assert all(torch.equal(v, actor.state_dict()[k]) for k, v in before_actor.items())
    moved = [k for k, v in before_critic.items() if not torch.equal(v, critic.state_dict()[k])]
    assert moved and not any(k.startswith("trunk.maps") for k in moved)
