"""The off-policy learners (SAC, TD3, DDPG) and their networks: equations, determinism, checkpoints, learning."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch
from goalbench.baselines.core.ddpg import DDPG, DDPGConfig
from goalbench.baselines.core.exploration import GaussianActionNoise
from goalbench.baselines.core.networks import (
    TanhGaussianActor,
    TransitionBatch,
    TwinQ,
    check_batch,
    soft_update,
)
from goalbench.baselines.core.normaliser import RunningNormaliser
from goalbench.baselines.core.sac import SAC, SACConfig
from goalbench.baselines.core.td3 import TD3, TD3Config

OBS, GOAL, ACT = 2, 2, 2  # the contextual bandit below
SMALL = (32, 32)


def make(cls: type, seed: int = 0, exploration: object = None, **overrides: object) -> SAC | TD3 | DDPG:
    config_class = {SAC: SACConfig, TD3: TD3Config, DDPG: DDPGConfig}[cls]
    config = config_class(**{"hidden_sizes": SMALL, **overrides})
    return cls(
        OBS,
        GOAL,
        -np.ones(ACT),
        np.ones(ACT),
        config,
        generator=torch.Generator().manual_seed(seed),
        exploration=exploration,
    )


def bandit_batch(n: int, generator: torch.Generator) -> TransitionBatch:
    """One-step goal reaching: reward −‖a − g‖, every transition terminal (so the optimal action is a = g)."""
    observation = torch.rand(n, OBS, generator=generator) * 2 - 1
    goal = torch.rand(n, GOAL, generator=generator) - 0.5
    action = torch.rand(n, ACT, generator=generator) * 2 - 1
    reward = -(action - goal).norm(dim=-1)
    return TransitionBatch(observation, goal, action, reward, observation, torch.ones(n))


def random_batch(n: int, generator: torch.Generator) -> TransitionBatch:
    """Arbitrary transitions with bootstrapping and terminal rows mixed, for equation and determinism checks."""
    return TransitionBatch(
        observation=torch.randn(n, OBS, generator=generator),
        desired_goal=torch.randn(n, GOAL, generator=generator),
        action=torch.rand(n, ACT, generator=generator) * 2 - 1,
        reward=torch.randn(n, generator=generator),
        next_observation=torch.randn(n, OBS, generator=generator),
        terminal=(torch.rand(n, generator=generator) < 0.3).float(),
    )


def evaluation_action(learner: SAC | TD3 | DDPG, observation: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    return learner.act(observation, goal, explore=False)


def parameters(learner: SAC | TD3 | DDPG) -> list[torch.Tensor]:
    modules = [learner.actor, learner.critic, learner.critic_target]
    if not isinstance(learner, SAC):
        modules.append(learner.actor_target)
    tensors = [p.detach().clone() for module in modules for p in module.parameters()]
    if isinstance(learner, SAC):
        tensors.append(learner.log_alpha.detach().clone())
    return tensors


def assert_same(first: list[torch.Tensor], second: list[torch.Tensor]) -> None:
    assert len(first) == len(second)
    assert all(torch.equal(a, b) for a, b in zip(first, second))


def cloned(generator: torch.Generator) -> torch.Generator:
    copy_ = torch.Generator(device=generator.device)
    copy_.set_state(generator.get_state())
    return copy_


# ---------------------------------------------------------------------------------------------- networks


def test_soft_update_copies_keeps_and_interpolates_exactly() -> None:
    source = TwinQ(OBS, GOAL, ACT, SMALL, generator=torch.Generator().manual_seed(0))
    original = TwinQ(OBS, GOAL, ACT, SMALL, generator=torch.Generator().manual_seed(1))

    kept = copy.deepcopy(original)
    soft_update(kept, source, 0.0)
    assert_same(list(kept.parameters()), list(original.parameters()))

    copied = copy.deepcopy(original)
    soft_update(copied, source, 1.0)
    assert_same(list(copied.parameters()), list(source.parameters()))

    mixed = copy.deepcopy(original)
    soft_update(mixed, source, 0.3)
    for result, old, new in zip(mixed.parameters(), original.parameters(), source.parameters()):
        expected = 0.7 * old.double() + 0.3 * new.double()
        torch.testing.assert_close(result.double(), expected, rtol=1e-6, atol=1e-7)
        assert not result.requires_grad or result.grad is None

    with pytest.raises(ValueError, match="tau"):
        soft_update(mixed, source, 1.5)


def test_tanh_gaussian_log_prob_matches_change_of_variables() -> None:
    low, high = np.array([-2.0, 0.0, -1.0]), np.array([2.0, 1.0, 3.0])
    actor = TanhGaussianActor(4, 2, low, high, SMALL, generator=torch.Generator().manual_seed(0))
    n = 20000
    observation = torch.randn(1, 4).expand(n, 4)
    goal = torch.randn(1, 2).expand(n, 2)
    with torch.no_grad():
        action, log_prob = actor.sample(observation, goal, torch.Generator().manual_seed(1))
        mean, log_std = (x[0].double() for x in actor(observation[:1], goal[:1]))
    assert action.shape == (n, 3) and log_prob.shape == (n,)
    assert torch.all(action >= torch.as_tensor(low, dtype=torch.float32))
    assert torch.all(action <= torch.as_tensor(high, dtype=torch.float32))

    # The density of y = tanh(u) in [-1, 1]^d, computed independently: u recovered by atanh, the Jacobian of tanh
    # by central differences.
    y = (action.double() - torch.as_tensor((high + low) / 2)) / torch.as_tensor((high - low) / 2)
    inside = y.abs().amax(dim=1) < 0.999
    assert inside.float().mean() > 0.95
    u = torch.atanh(y[inside])
    step = 1e-6
    jacobian = (torch.tanh(u + step) - torch.tanh(u - step)) / (2 * step)
    reference = torch.distributions.Normal(mean, log_std.exp()).log_prob(u).sum(dim=1) - jacobian.log().sum(dim=1)
    torch.testing.assert_close(log_prob[inside].double(), reference, rtol=0, atol=2e-3)

    # And the pre-tanh samples really are N(μ, σ²).
    standard_error = log_std.exp() / math.sqrt(n)
    assert torch.all((torch.atanh(y.clamp(-1 + 1e-7, 1 - 1e-7)).mean(dim=0) - mean).abs() < 5 * standard_error)


def test_saturated_tanh_gaussian_stays_in_bounds_with_finite_log_prob() -> None:
    actor = TanhGaussianActor(OBS, GOAL, [-1.0, 0.0], [1.0, 2.0], SMALL, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        actor.net[-1].bias[:ACT] = 40.0  # mean far into tanh's flat tail: tanh(u) rounds to 1
    observation, goal = torch.zeros(100, OBS), torch.zeros(100, GOAL)
    with torch.no_grad():
        action, log_prob = actor.sample(observation, goal, torch.Generator().manual_seed(0))
        mean_action = actor.mean_action(observation, goal)
    assert torch.all(torch.isfinite(log_prob))
    assert torch.equal(action, torch.tensor([[1.0, 2.0]]).expand(100, 2))
    assert torch.equal(mean_action, action)


def test_twin_q_shapes_and_single_q_option() -> None:
    observation, goal, action = torch.zeros(5, OBS), torch.zeros(5, GOAL), torch.zeros(5, ACT)
    twin = TwinQ(OBS, GOAL, ACT, SMALL, generator=torch.Generator().manual_seed(0))
    single = TwinQ(OBS, GOAL, ACT, SMALL, generator=torch.Generator().manual_seed(0), num_q=1)
    assert twin(observation, goal, action).shape == (2, 5)
    assert single(observation, goal, action).shape == (1, 5)
    torch.testing.assert_close(twin.q1(observation, goal, action), twin(observation, goal, action)[0])
    # The two critics are initialised independently.
    assert not torch.equal(twin.critics[0][0].weight, twin.critics[1][0].weight)
    with pytest.raises(ValueError, match="num_q"):
        TwinQ(OBS, GOAL, ACT, SMALL, generator=torch.Generator(), num_q=3)


def test_bad_inputs_are_rejected_with_clear_errors() -> None:
    with pytest.raises(ValueError, match="low < high"):
        TanhGaussianActor(OBS, GOAL, [1.0, 0.0], [1.0, 1.0], SMALL, generator=torch.Generator())
    with pytest.raises(ValueError, match="1-D arrays of one shape"):
        TanhGaussianActor(OBS, GOAL, [-1.0], [1.0, 1.0], SMALL, generator=torch.Generator())
    with pytest.raises(ValueError, match="tau"):
        SACConfig(tau=0.0)
    with pytest.raises(ValueError, match="policy_delay"):
        TD3Config(policy_delay=0)
    with pytest.raises(ValueError, match="hidden_sizes"):
        DDPGConfig(hidden_sizes=(64, 0))
    assert SACConfig(hidden_sizes=[64, 64]).hidden_sizes == (64, 64)  # type: ignore[arg-type]

    batch = random_batch(8, torch.Generator().manual_seed(0))
    wrong = TransitionBatch(**{**batch.__dict__, "reward": batch.reward[:, None]})
    with pytest.raises(ValueError, match=r"batch.reward has shape \(8, 1\), expected \(8,\)"):
        check_batch(wrong, OBS, GOAL, ACT)
    with pytest.raises(ValueError, match="batch.reward"):
        make(SAC).update(wrong)
    with pytest.raises(ValueError, match="torch.Generator"):
        make(SAC).act(torch.zeros(OBS), torch.zeros(GOAL), explore=True)
    with pytest.raises(ValueError, match="torch.Generator"):
        make(TD3, exploration=GaussianActionNoise(0.1)).act(torch.zeros(OBS), torch.zeros(GOAL), explore=True)


# ---------------------------------------------------------------------------------------------- equations


def test_sac_losses_follow_the_documented_equations() -> None:
    learner = make(SAC, reward_scale=2.0, gamma=0.9, initial_alpha=0.5, critic_lr=1e-2, tau=0.2)
    data = torch.Generator().manual_seed(0)
    for _ in range(5):  # so the two critics and the targets differ
        learner.update(random_batch(16, data))
    batch = random_batch(16, data)
    noise = cloned(learner.generator)
    alpha = learner.log_alpha.exp().item()
    with torch.no_grad():
        next_action, next_log_prob = learner.actor.sample(batch.next_observation, batch.desired_goal, noise)
        next_q = learner.critic_target(batch.next_observation, batch.desired_goal, next_action)
        assert not torch.allclose(next_q[0], next_q[1])
        target = 2.0 * batch.reward + 0.9 * (1 - batch.terminal) * (next_q.min(dim=0).values - alpha * next_log_prob)
        q = learner.critic(batch.observation, batch.desired_goal, batch.action)
        critic_loss = ((q[0] - target) ** 2).mean() + ((q[1] - target) ** 2).mean()
        action, log_prob = learner.actor.sample(batch.observation, batch.desired_goal, noise)
        q_policy = learner.critic(batch.observation, batch.desired_goal, action).min(dim=0).values
        actor_loss = (alpha * log_prob - q_policy).mean()
        alpha_loss = -(alpha * (log_prob - ACT)).mean()  # target entropy −dim(A)
    diagnostics = learner.update(batch)
    assert diagnostics["critic_loss"] == pytest.approx(critic_loss.item(), rel=1e-5)
    assert diagnostics["actor_loss"] == pytest.approx(actor_loss.item(), rel=1e-5)
    assert diagnostics["alpha_loss"] == pytest.approx(alpha_loss.item(), rel=1e-5)
    assert diagnostics["alpha"] == pytest.approx(alpha, rel=1e-6)
    assert diagnostics["entropy"] == pytest.approx(-log_prob.mean().item(), rel=1e-5)


def test_td3_critic_loss_uses_smoothed_target_policy_and_twin_min() -> None:
    # Noise 0.5 clipped at 0.3, so the clip binds for about half the draws.
    learner = make(
        TD3,
        reward_scale=2.0,
        gamma=0.9,
        critic_lr=1e-2,
        tau=0.2,
        policy_delay=1,
        target_noise=0.5,
        target_noise_clip=0.3,
    )
    data = torch.Generator().manual_seed(0)
    for _ in range(5):
        learner.update(random_batch(16, data))
    batch = random_batch(16, data)
    noise = torch.randn(16, ACT, generator=cloned(learner.generator))
    with torch.no_grad():
        smoothed = learner.actor_target(batch.next_observation, batch.desired_goal) + (0.5 * noise).clamp(-0.3, 0.3)
        next_action = smoothed.clamp(-1.0, 1.0)
        next_q = learner.critic_target(batch.next_observation, batch.desired_goal, next_action).min(dim=0).values
        target = 2.0 * batch.reward + 0.9 * (1 - batch.terminal) * next_q
        q = learner.critic(batch.observation, batch.desired_goal, batch.action)
        critic_loss = ((q - target) ** 2).mean(dim=1).sum()
        action = learner.actor(batch.observation, batch.desired_goal)
        actor_loss = -learner.critic.q1(batch.observation, batch.desired_goal, action).mean()
    diagnostics = learner.update(batch)
    assert diagnostics["critic_loss"] == pytest.approx(critic_loss.item(), rel=1e-5)
    assert diagnostics["actor_loss"] == pytest.approx(actor_loss.item(), rel=1e-5)


def test_ddpg_losses_follow_the_documented_equations() -> None:
    learner = make(DDPG, reward_scale=2.0, gamma=0.9, critic_lr=1e-2, tau=0.2)
    data = torch.Generator().manual_seed(0)
    for _ in range(5):
        learner.update(random_batch(16, data))
    batch = random_batch(16, data)
    with torch.no_grad():
        next_action = learner.actor_target(batch.next_observation, batch.desired_goal)
        next_q = learner.critic_target.q1(batch.next_observation, batch.desired_goal, next_action)
        target = 2.0 * batch.reward + 0.9 * (1 - batch.terminal) * next_q
        critic_loss = ((learner.critic.q1(batch.observation, batch.desired_goal, batch.action) - target) ** 2).mean()
        action = learner.actor(batch.observation, batch.desired_goal)
        actor_loss = -learner.critic.q1(batch.observation, batch.desired_goal, action).mean()
    diagnostics = learner.update(batch)
    assert diagnostics["critic_loss"] == pytest.approx(critic_loss.item(), rel=1e-5)
    assert diagnostics["actor_loss"] == pytest.approx(actor_loss.item(), rel=1e-5)


@pytest.mark.parametrize("cls", [SAC, TD3, DDPG])
def test_each_update_takes_one_adam_step_with_each_learning_rate(cls: type) -> None:
    # Adam's first step moves every parameter with a non-zero gradient by lr (m̂/√v̂ = ±1), so the largest change
    # shows which learning rate reached which optimiser, and that each stepped once.
    learner = make(cls, actor_lr=1e-3, critic_lr=3e-3, **({"alpha_lr": 2e-3} if cls is SAC else {}))
    actor = [p.detach().clone() for p in learner.actor.parameters()]
    critic = [p.detach().clone() for p in learner.critic.parameters()]
    learner.update(random_batch(16, torch.Generator().manual_seed(0)))
    actor_change = max((a - b).abs().max().item() for a, b in zip(learner.actor.parameters(), actor))
    critic_change = max((a - b).abs().max().item() for a, b in zip(learner.critic.parameters(), critic))
    assert actor_change == pytest.approx(1e-3, rel=1e-3)
    assert critic_change == pytest.approx(3e-3, rel=1e-3)
    if cls is SAC:
        assert abs(learner.log_alpha.item()) == pytest.approx(2e-3, rel=1e-3)


def test_td3_delays_actor_and_target_updates() -> None:
    learner = make(TD3, policy_delay=3)
    data = torch.Generator().manual_seed(0)
    actor_steps, target_steps, critic_steps, reported = [], [], [], []
    for _ in range(7):
        before = [copy.deepcopy(m.state_dict()) for m in (learner.actor, learner.actor_target, learner.critic)]
        diagnostics = learner.update(random_batch(16, data))
        after = [m.state_dict() for m in (learner.actor, learner.actor_target, learner.critic)]
        changed = [any(not torch.equal(b[k], a[k]) for k in b) for b, a in zip(before, after)]
        actor_steps.append(changed[0])
        target_steps.append(changed[1])
        critic_steps.append(changed[2])
        reported.append("actor_loss" in diagnostics)
    delayed = [True, False, False, True, False, False, True]
    assert actor_steps == delayed
    assert target_steps == delayed
    assert reported == delayed
    assert all(critic_steps)


def test_automatic_alpha_moves_toward_the_target_entropy() -> None:
    data = torch.Generator().manual_seed(0)
    # Default target −dim(A) is below the initial policy's entropy: α must fall.
    falling = make(SAC, alpha_lr=1e-2)
    # A target above the largest entropy on [-1, 1]^2 (2 log 2): α must rise.
    rising = make(SAC, alpha_lr=1e-2, target_entropy=5.0)
    fixed = make(SAC, automatic_entropy_tuning=False, initial_alpha=0.3)
    for _ in range(30):
        batch = bandit_batch(64, data)
        low, high, constant = falling.update(batch), rising.update(batch), fixed.update(batch)
    assert low["entropy"] > -ACT and low["alpha"] < 0.8
    assert high["alpha"] > 1.25
    assert constant["alpha"] == pytest.approx(0.3)


# ---------------------------------------------------------------------------------------------- reproducibility


@pytest.mark.parametrize("cls", [SAC, TD3, DDPG])
def test_same_seed_and_batches_give_identical_parameters(cls: type) -> None:
    global_state = torch.random.get_rng_state()
    first, second, other = make(cls, seed=3), make(cls, seed=3), make(cls, seed=4)
    assert_same(parameters(first), parameters(second))
    assert not torch.equal(parameters(first)[0], parameters(other)[0])
    data_first, data_second = torch.Generator().manual_seed(0), torch.Generator().manual_seed(0)
    for _ in range(4):
        first.update(random_batch(16, data_first))
        second.update(random_batch(16, data_second))
    assert_same(parameters(first), parameters(second))
    # Nothing above drew from the global torch RNG.
    assert torch.equal(torch.random.get_rng_state(), global_state)


@pytest.mark.parametrize("cls", [SAC, TD3, DDPG])
def test_state_dict_round_trip_gives_the_identical_next_updates(cls: type) -> None:
    data = torch.Generator().manual_seed(0)
    original = make(cls, seed=0, policy_delay=3) if cls is TD3 else make(cls, seed=0)
    for _ in range(4):
        original.update(random_batch(16, data))
    state = original.state_dict()
    batches = [random_batch(16, data) for _ in range(3)]
    expected = [original.update(batch) for batch in batches]  # the snapshot must not follow these updates

    restored = make(cls, seed=1, policy_delay=3) if cls is TD3 else make(cls, seed=1)
    restored.load_state_dict(state)
    assert [restored.update(batch) for batch in batches] == expected
    assert_same(parameters(restored), parameters(original))

    with pytest.raises(ValueError, match="keys"):
        restored.load_state_dict({**state, "extra": 1})


@pytest.mark.parametrize("cls", [SAC, TD3, DDPG])
@pytest.mark.parametrize("field", ["reward", "observation"])
def test_non_finite_batch_raises_and_leaves_the_learner_unchanged(cls: type, field: str) -> None:
    learner = make(cls)
    batch = random_batch(16, torch.Generator().manual_seed(0))
    poisoned = getattr(batch, field).clone()
    poisoned.view(-1)[3] = float("nan")
    before = parameters(learner)
    with pytest.raises(FloatingPointError, match=rf"critic_loss is nan.*batch\.{field}"):
        learner.update(TransitionBatch(**{**batch.__dict__, field: poisoned}))
    assert_same(parameters(learner), before)
    assert learner.num_updates == 0


@pytest.mark.parametrize("cls", [SAC, TD3, DDPG])
def test_tensors_live_on_the_given_device(cls: type) -> None:
    config_class = {SAC: SACConfig, TD3: TD3Config, DDPG: DDPGConfig}[cls]
    device = torch.device("cpu")
    learner = cls(
        OBS,
        GOAL,
        -np.ones(ACT),
        np.ones(ACT),
        config_class(hidden_sizes=SMALL),
        generator=torch.Generator().manual_seed(0),
        device=device,
        exploration=GaussianActionNoise(0.3),
    )
    modules = [learner.actor, learner.critic, learner.critic_target]
    assert all(t.device == device for m in modules for t in [*m.parameters(), *m.buffers()])
    observation, goal = np.zeros((3, OBS)), np.zeros((3, GOAL))  # numpy inputs are converted
    action = learner.act(observation, goal, explore=True, generator=torch.Generator().manual_seed(0))
    assert action.device == device and action.dtype == torch.float32 and action.shape == (3, ACT)
    assert torch.all(action.abs() <= 1.0)
    assert evaluation_action(learner, torch.zeros(OBS), torch.zeros(GOAL)).shape == (ACT,)
    if cls is not DDPG:
        assert learner.generator.device == device


# ---------------------------------------------------------------------------------------------- learning


@pytest.mark.parametrize(
    ("cls", "overrides"),
    [
        (SAC, {"initial_alpha": 0.01}),  # a small α: the bandit's rewards are O(0.1)
        (TD3, {}),
        (DDPG, {"actor_lr": 1e-3}),  # the default 1e-4 is slow for 300 updates
    ],
)
def test_learner_solves_a_one_step_goal_reaching_bandit(cls: type, overrides: dict[str, object]) -> None:
    learner = make(cls, hidden_sizes=(64, 64), **overrides)
    evaluation = bandit_batch(512, torch.Generator().manual_seed(999))
    initial = (
        (evaluation_action(learner, evaluation.observation, evaluation.desired_goal) - evaluation.desired_goal)
        .norm(dim=-1)
        .mean()
        .item()
    )
    data = torch.Generator().manual_seed(0)
    critic_losses = [learner.update(bandit_batch(128, data))["critic_loss"] for _ in range(300)]
    final = (
        (evaluation_action(learner, evaluation.observation, evaluation.desired_goal) - evaluation.desired_goal)
        .norm(dim=-1)
        .mean()
        .item()
    )
    # Measured over seeds 0-4: initial ≈ 0.4; final 0.04-0.06 (SAC), 0.06-0.09 (TD3), 0.07-0.09 (DDPG); the
    # critic loss falls about 100-fold.
    assert final < 0.15 and final < 0.4 * initial
    assert np.mean(critic_losses[-20:]) < 0.1 * np.mean(critic_losses[:20])


# ---------------------------------------------------------------------------------------------- input normalisation


def test_running_normaliser_follows_baselines_her_statistics_and_clips() -> None:
    normaliser = RunningNormaliser(3)
    # Before any update: mean 0, std 1, so inputs are only clipped to ±5.
    torch.testing.assert_close(normaliser(np.array([[0.5, -7.0, 300.0]])), torch.tensor([[0.5, -5.0, 5.0]]))
    rng = np.random.default_rng(0)
    values = np.c_[rng.normal(2.0, 3.0, 500), np.full(500, 0.42), rng.normal(0.0, 1.0, 500)]
    values[0, 2] = 1e6  # counted as 200, baselines' clip_obs
    normaliser.update(values[:200])
    normaliser.update(values[200:])  # in two parts: the sums are what counts
    clipped = np.clip(values, -200.0, 200.0)
    assert normaliser.count == 500
    np.testing.assert_allclose(normaliser.mean.numpy(), clipped.mean(axis=0), rtol=1e-6)
    expected_std = np.maximum(clipped.std(axis=0), 0.01)  # a constant input gets baselines' floor, norm_eps
    np.testing.assert_allclose(normaliser.std.numpy(), expected_std, rtol=1e-5)
    assert normaliser.std[1].item() == pytest.approx(0.01)
    inputs = np.array([[2.0, 0.43, 0.0], [1e4, 0.0, -1e4]], dtype=np.float32)
    expected = np.clip((np.clip(inputs, -200, 200) - clipped.mean(axis=0)) / expected_std, -5.0, 5.0)
    np.testing.assert_allclose(normaliser(inputs).numpy(), expected, rtol=1e-5, atol=1e-6)
    assert normaliser(torch.zeros(4, 3)).dtype == torch.float32

    restored = RunningNormaliser(3)
    restored.load_state_dict(normaliser.state_dict())
    assert torch.equal(restored.mean, normaliser.mean) and torch.equal(restored.std, normaliser.std)
    with pytest.raises(ValueError, match="last axis of size 3"):
        normaliser.update(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="finite"):
        normaliser.update(np.full((1, 3), np.nan))
    with pytest.raises(ValueError, match=r"shape \(2,\), expected \(3,\)"):
        restored.load_state_dict({"sum": np.zeros(2), "sum_of_squares": np.zeros(2), "count": 1})


def shifted_statistics(learner: DDPG, generator: torch.Generator) -> None:
    """Statistics far from the raw batches' (mean 3, std 2), so normalising changes every input."""
    learner.update_input_statistics(
        3.0 + 2.0 * torch.randn(256, OBS, generator=generator).numpy(),
        3.0 + 2.0 * torch.randn(256, GOAL, generator=generator).numpy(),
    )


def test_ddpg_with_normalised_inputs_is_ddpg_on_normalised_batches() -> None:
    normalised, plain = make(DDPG, seed=0, normalise_inputs=True), make(DDPG, seed=0)
    assert plain.observation_normaliser is None and plain.goal_normaliser is None
    data = torch.Generator().manual_seed(0)
    shifted_statistics(normalised, data)
    for _ in range(3):
        batch = random_batch(16, data)
        by_hand = TransitionBatch(
            **{
                **batch.__dict__,
                "observation": normalised.observation_normaliser(batch.observation),
                "next_observation": normalised.observation_normaliser(batch.next_observation),
                "desired_goal": normalised.goal_normaliser(batch.desired_goal),
            }
        )
        assert normalised.update(batch) == plain.update(by_hand)  # every network, targets included, sees them
    assert_same(parameters(normalised), parameters(plain))
    observation, goal = random_batch(5, data).observation, random_batch(5, data).desired_goal
    torch.testing.assert_close(
        normalised.act(observation, goal, explore=False),
        plain.act(normalised.observation_normaliser(observation), normalised.goal_normaliser(goal), explore=False),
        rtol=0,
        atol=0,
    )
    with pytest.raises(ValueError, match="normalise_inputs is off"):
        plain.update_input_statistics(np.zeros((1, OBS)), np.zeros((1, GOAL)))


def test_ddpg_normaliser_state_round_trips_and_a_config_mismatch_is_refused() -> None:
    data = torch.Generator().manual_seed(0)
    original = make(DDPG, seed=0, normalise_inputs=True)
    shifted_statistics(original, data)
    original.update(random_batch(16, data))
    state = original.state_dict()
    batches = [random_batch(16, data) for _ in range(3)]
    expected = [original.update(batch) for batch in batches]
    shifted_statistics(original, data)
    assert state["observation_normaliser"]["count"] == 256  # the snapshot does not follow later statistics

    restored = make(DDPG, seed=1, normalise_inputs=True)
    restored.load_state_dict(state)
    assert [restored.update(batch) for batch in batches] == expected
    assert_same(parameters(restored), parameters(original))
    with pytest.raises(ValueError, match="config mismatch"):
        make(DDPG).load_state_dict(state)
    with pytest.raises(ValueError, match="config mismatch"):
        restored.load_state_dict(make(DDPG).state_dict())


@pytest.mark.parametrize(
    "device",
    ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device"))],
)
def test_ddpg_normalisers_live_on_the_learners_device(device: str) -> None:
    learner = DDPG(
        OBS,
        GOAL,
        -np.ones(ACT),
        np.ones(ACT),
        DDPGConfig(hidden_sizes=SMALL, normalise_inputs=True),
        generator=torch.Generator().manual_seed(0),
        device=device,
        exploration=GaussianActionNoise(0.3),
    )
    data = torch.Generator().manual_seed(0)
    shifted_statistics(learner, data)
    for normaliser in (learner.observation_normaliser, learner.goal_normaliser):
        assert normaliser.mean.device.type == device and normaliser.std.device.type == device
    batch = random_batch(16, data)
    learner.update(TransitionBatch(**{name: tensor.to(device) for name, tensor in batch.__dict__.items()}))
    action = learner.act(
        np.zeros((3, OBS)), np.zeros((3, GOAL)), explore=True, generator=torch.Generator().manual_seed(0)
    )
    assert action.device.type == device and action.shape == (3, ACT)
    moved = make(DDPG, normalise_inputs=True)
    moved.load_state_dict(learner.state_dict())  # a checkpoint from one device loads on another
    assert moved.observation_normaliser.mean.device.type == "cpu"
    torch.testing.assert_close(moved.observation_normaliser.mean, learner.observation_normaliser.mean.cpu())
