"""The policy's observations: the batched windows against windows(), the map variants, the
episode-start padding, the predictor in the loop (seeded, shared messages against recomputed
ones) and the config's one-line errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from coopuq.models.cooperative import CooperativePredictor
from coopuq.models.sogmp import PredictorConfig
from coopuq.ogm import warp_grid
from coopuq.perception.config import WindowConfig
from coopuq.perception.online import OnlineWindows
from coopuq.rl.observations import (
    ADDED_THRESHOLD,
    ObservationConfig,
    PolicyObservations,
    added_uncertainty,
)
from coopuq.rl.vector_env import VectorEnv
from coopuq.sim.env import CoopNavEnv
from coopuq.sim.scenarios import load_scenario

ENV = load_scenario("train", max_steps=6, num_pedestrians=[3, 4], goal_radius=2.0)
STEPS = 16  # two auto-resets of every env


pytestmark = pytest.mark.usefixtures("one_torch_thread")


def heading_for_goal(batch) -> np.ndarray:
    norm = np.linalg.norm(batch.goal, axis=-1, keepdims=True)
    return batch.goal / np.maximum(norm, 1e-9)


@pytest.fixture(scope="module")
def live():
    """Two envs driven at their goals (robots collide, time out, reset), and their beams."""
    with VectorEnv(ENV, 2, seed=5) as envs:
        batches = [envs.reset()]
        for _ in range(STEPS):
            batches.append(envs.step(heading_for_goal(batches[-1])))
        return batches, envs.beam_angles


# narrower than the smoke widths: the forwards dominate these tests' time
TINY = PredictorConfig(
    hidden=2, enc1=4, enc2=4, res_hidden=2, res_layers=1, latent=1, decoder="direct"
)


def predictor(fusion: str, aggregate: str) -> CooperativePredictor:
    torch.manual_seed(0)
    return CooperativePredictor(TINY, fusion, aggregate).eval()


@pytest.mark.parametrize(
    "window",
    [
        WindowConfig(fusion="none", delay=2),
        WindowConfig(fusion="early", delay=2),
        WindowConfig(fusion="late", delay=2),
        WindowConfig(fusion="early", neighbor_windows=True, delay=1, max_delay=2, pose_noise=0.2),
    ],
    ids=["none", "early", "late", "early-noisy"],
)
def test_batched_windows_equal_the_windows_one_at_a_time(live, window):
    batches, angles = live
    buf = OnlineWindows(window, 2, 3, angles, ENV.max_range, ENV.robot.radius, seed=7)
    compared, grids, heard = 0, 0.0, 0.0
    for batch in batches:
        starts = np.flatnonzero(batch.episode_start.any(1) & (buf.steps > 0))
        if len(starts):
            buf.reset(starts)
        buf.push(batch.scans, batch.poses, batch.observed)
        one, every = buf.windows(), buf.windows_batched()
        assert one.keys() == every.keys()
        for key in one:
            assert one[key].dtype == every[key].dtype, key
            assert np.array_equal(one[key], every[key]), key
        compared += int(one["ready"].sum())
        grids += float(one["past"].sum())
        heard += float(one["neighbor_mask"].sum())
    assert compared > 30 and grids > 0 and (heard > 0) == (window.fusion != "none")


def test_map_variants_shapes_padding_and_zero_rows(live):
    batches, _ = live
    truncated_seen = False
    variants = [
        ("perception", "channels", "none", None, (5, 1)),
        ("perception", "channels", "early", None, (5, 1)),
        ("prediction", "channels", "early", ("early", "none"), (6, 1)),
        ("uncertainty", "channels", "early", ("early", "uncertainty"), (6, 2)),
        ("uncertainty", "added", "late", ("late", "max"), (6, 1)),
    ]
    for obs, unc_input, fusion, model, (t_len, c_len) in variants:
        cfg = ObservationConfig(obs=obs, uncertainty_input=unc_input, samples=1)
        net = predictor(*model) if model else None
        policy_obs = PolicyObservations(cfg, ENV, 2, fusion, net, seed=1)
        for step, batch in enumerate(batches[:7]):  # truncated at step 6
            policy_obs.push(batch)
            out = policy_obs.build()
            assert out["maps"].shape == (2, 3, t_len, c_len, 64, 64), obs
            assert out["ego"].shape == (2, 3, 4) and out["neighbors"].shape == (2, 3, 2, 8)
            assert all(v.dtype == torch.float32 for v in out.values())
            gone = torch.from_numpy(~batch.observed)
            assert not out["maps"][gone].any() and not out["ego"][gone].any()
            if net is not None:
                assert out["pred"].shape == out["unc"].shape == (2, 3, 5, 64, 64)
                assert not out["pred"][gone].any()
                assert 0 <= float(out["unc"].min()) and float(out["unc"].max()) <= 1
            if batch.truncated.any():  # final observations: still in the world
                assert out["maps"][torch.from_numpy(batch.truncated)].flatten(1).any(1).all()
                truncated_seen = True
            if step == 0:  # the robots stood still at their start: τ equal frames
                first = out["maps"][:, :, 0]
                if obs == "perception":
                    assert (out["maps"] == first[:, :, None]).all() and first.any()
                if obs == "uncertainty" and unc_input == "channels":
                    assert not out["maps"][:, :, 0, 1].any()  # the current grid's unc is 0
    assert truncated_seen


def test_late_perception_is_the_max_of_the_warped_neighbour_grids(live):
    """Against coopuq.ogm.warp_grid (numpy) on the windows themselves."""
    batches, angles = live
    policy_obs = PolicyObservations(ObservationConfig(), ENV, 2, "late")
    for batch in batches[:6]:
        policy_obs.push(batch)
        maps = policy_obs.build(numpy=True)["maps"][:, :, :, 0]
    w = policy_obs.buffer.windows()
    checked = 0
    for e in range(2):
        for i in range(3):
            want = w["past"][e, i].copy()
            for slot in np.flatnonzero(w["neighbor_mask"][e, i]):
                warped, _ = warp_grid(
                    w["neighbor_past"][e, i, slot], w["neighbor_pose"][e, i, slot], np.zeros(3)
                )
                want = np.maximum(want, warped)
                checked += 1
            assert np.allclose(maps[e, i], want, atol=1e-5)
    assert checked and (maps > w["past"]).any()


def test_predictions_are_seeded_and_leave_the_global_generator_alone(live):
    batches, _ = live
    cfg = ObservationConfig(obs="uncertainty", samples=2)
    torch.manual_seed(99)
    expected = torch.rand(3)
    runs = []
    for _ in range(2):
        net = predictor("early", "uncertainty")
        policy_obs = PolicyObservations(cfg, ENV, 2, "early", net, seed=3)
        torch.manual_seed(99)
        outs = []
        for batch in batches[:4]:
            policy_obs.push(batch)
            outs.append(policy_obs.build()["maps"])
        runs.append(outs)
        assert torch.equal(torch.rand(3), expected)  # the builds drew nothing from it
    for a, b in zip(*runs, strict=True):
        assert torch.equal(a, b)
    assert not torch.equal(runs[0][2], runs[0][3])


@pytest.mark.parametrize(
    "fusion, aggregate, delay",
    [
        pytest.param("early", "uncertainty", 0, marks=pytest.mark.slow),
        ("early", "uncertainty", 2),
        pytest.param("late", "max", 1, marks=pytest.mark.slow),
    ],
)
def test_shared_messages_equal_recomputed_ones_with_deterministic_latents(
    live, monkeypatch, fusion, aggregate, delay
):
    """With z = μ the forecasts are deterministic: the neighbours' forecasts an ego recomputes
    from their windows equal the ones they sent d steps ago (the ring, the start padding)."""
    monkeypatch.setattr("coopuq.models.sogmp.reparameterize", lambda mu, logvar: mu)
    batches, _ = live
    net = predictor(fusion, aggregate)
    outs = {}
    for messages in ("shared", "recompute"):
        cfg = ObservationConfig(obs="uncertainty", samples=2, delay=delay, messages=messages)
        policy_obs = PolicyObservations(cfg, ENV, 2, fusion, net, seed=0)
        outs[messages] = []
        for batch in batches[:10]:  # through a reset, and d steps after it
            policy_obs.push(batch)
            outs[messages].append(policy_obs.build())
    heard = 0
    for a, b in zip(outs["shared"], outs["recompute"], strict=True):
        for key in ("pred", "unc"):
            assert torch.allclose(a[key], b[key], atol=1e-5), key
        heard += int(a["neighbor_mask"].sum())
    assert heard > 0


def test_recomputed_forecasts_are_the_models_forward(live):
    batches, _ = live
    net = predictor("early", "uncertainty")
    cfg = ObservationConfig(obs="prediction", messages="recompute")
    policy_obs = PolicyObservations(cfg, ENV, 2, "early", net, seed=0, runtime="eager")
    for batch in batches[:3]:
        policy_obs.push(batch)
    w = policy_obs.buffer.windows_batched()
    seed = int(np.random.SeedSequence([0, 0]).generate_state(1)[0])
    out = policy_obs.build()
    rows = {
        k: torch.from_numpy(v[w["ready"]])
        for k, v in w.items()
        if k not in ("ready", "index", "poses")
    }
    torch.manual_seed(seed)
    with torch.no_grad():
        want = net(rows, samples=4)
    got = out["pred"][torch.from_numpy(w["ready"])]
    assert torch.equal(got, want["pred"]) and torch.equal(
        out["unc"][torch.from_numpy(w["ready"])], want["uncertainty"].clamp(0, 1)
    )


def test_added_uncertainty_uses_the_converted_threshold():
    assert ADDED_THRESHOLD == pytest.approx(0.3 / math.log(2.0)) and 0.43 < ADDED_THRESHOLD < 0.44
    pred = torch.tensor([0.2, 0.2, 0.9])
    unc = torch.tensor([0.5, 0.4, 0.44])
    assert torch.allclose(added_uncertainty(pred, unc), torch.tensor([0.7, 0.2, 1.34]))


def test_config_errors_are_one_line_and_name_the_option():
    for kwargs, match in (
        ({"obs": "lidar"}, "policy.obs must be perception, prediction or uncertainty, got 'lidar'"),
        ({"uncertainty_input": "sum"}, "policy.uncertainty_input"),
        ({"samples": 0}, "policy.samples"),
        ({"delay": -1}, "policy.delay"),
        ({"messages": "all"}, "policy.messages"),
    ):
        with pytest.raises(ValueError, match=match) as info:
            ObservationConfig(**kwargs)
        assert "\n" not in str(info.value)
    with pytest.raises(ValueError, match="needs a predictor"):
        PolicyObservations(ObservationConfig(obs="prediction"), ENV, 2, "early")
    with pytest.raises(ValueError, match="predictor was built for 'late'"):
        PolicyObservations(
            ObservationConfig(obs="prediction"), ENV, 2, "early", predictor("late", "max")
        )
    training = predictor("early", "none").train()
    with pytest.raises(ValueError, match="eval mode"):
        PolicyObservations(ObservationConfig(obs="prediction"), ENV, 2, "early", training)


def test_pushing_some_envs_only(live):
    batches, angles = live
    buf = OnlineWindows(WindowConfig(), 2, 3, angles, ENV.max_range, ENV.robot.radius)
    b = batches[0]
    buf.push(b.scans[1:], b.poses[1:], b.observed[1:], envs=[1])
    assert buf.steps.tolist() == [0, 1]
    for envs in ([2], [1, 1]):
        with pytest.raises(ValueError, match="envs must be distinct indices in"):
            buf.push(b.scans[:1], b.poses[:1], b.observed[:1], envs=envs)
    with pytest.raises(ValueError, match=r"scans must have shape \(1, 3, 720\)"):
        buf.push(b.scans, b.poses[:1], b.observed[:1], envs=[0])


@pytest.mark.parametrize(
    "variant", ["perception", pytest.param("uncertainty", marks=pytest.mark.slow)]
)
def test_the_pettingzoo_wrapper_passes_the_api_test(variant):
    from pettingzoo.test import parallel_api_test

    from coopuq.rl.pettingzoo_obs import PredictiveObservationEnv

    obs_cfg = ObservationConfig(obs=variant, samples=2)
    net = predictor("early", "uncertainty") if variant == "uncertainty" else None
    env = PredictiveObservationEnv(ENV, obs_cfg, "early", net, seed=0)
    parallel_api_test(env, num_cycles=10)
    obs, _ = env.reset(seed=1)
    plain = CoopNavEnv(ENV, seed=0)
    plain_obs, _ = plain.reset(seed=1)
    for _ in range(ENV.max_steps):
        for agent, o in obs.items():
            space = env.observation_space(agent)
            assert space.contains(o), agent
            assert np.array_equal(o["ego"][:2], plain_obs[agent]["goal"])
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, terms, truncs, infos = env.step(actions)
        plain_obs, *want = plain.step(actions)
        assert [rewards, terms, truncs, infos] == want
    assert not env.agents  # every robot reached its end within max_steps


@pytest.mark.parametrize(
    "runtime", ["channels_last", pytest.param("compile", marks=pytest.mark.slow)]
)
def test_the_faster_runtimes_give_the_same_forecasts(live, runtime, monkeypatch):
    if runtime == "compile":  # inductor draws its own normals: compare with z = μ
        monkeypatch.setattr("coopuq.models.sogmp.reparameterize", lambda mu, logvar: mu)
    batches, _ = live
    net = predictor("early", "uncertainty")
    cfg = ObservationConfig(obs="uncertainty", samples=2)
    eager = PolicyObservations(cfg, ENV, 2, "early", net, runtime="eager")
    other = PolicyObservations(cfg, ENV, 2, "early", net, runtime=runtime)
    for batch in batches[:4]:
        eager.push(batch)
        other.push(batch)
        a, b = eager.build(), other.build()  # channels_last: the same seeds, the same draws
        assert torch.allclose(a["maps"], b["maps"], atol=1e-5)
    with pytest.raises(ValueError, match="runtime must be channels_last, eager or compile"):
        PolicyObservations(cfg, ENV, 2, "early", net, runtime="onnx")


@pytest.mark.parametrize("fusion, aggregate", [("late", "uncertainty"), ("early", "uncertainty")])
def test_a_step_where_every_robot_has_left_gives_zero_forecasts(live, fusion, aggregate):
    """The last batch of a single env whose robots all terminated observes nobody: no forward
    over zero windows (a one-env evaluation records that state for Fig. 5)."""
    import dataclasses

    batches, _ = live
    cfg = ObservationConfig(obs="uncertainty", samples=1)
    policy_obs = PolicyObservations(cfg, ENV, 2, fusion, predictor(fusion, aggregate), seed=1)
    policy_obs.push(batches[0])
    policy_obs.build()
    nobody = np.zeros_like(batches[1].observed)
    empty = dataclasses.replace(
        batches[1], observed=nobody, active=nobody, episode_start=nobody.copy()
    )
    policy_obs.push(empty)
    out = policy_obs.build()
    assert out["pred"].shape == (2, 3, 5, 64, 64)
    assert not out["pred"].any() and not out["unc"].any() and not out["maps"].any()
