"""DisCo RL and Conditional DisCo RL (Nasiriany et al., 2021; thesis §5.1, Alg. 6, App. E.1.4), on SAC.

The goal is a distribution p_g(s; ω) fitted from examples; the policy π(a | s, ω) sees its parameters:
    r(s′; ω) = log p_g(s′; ω)                                       (Eq. 5.1, constants dropped)
    Gaussian ω = (μ, P):   r = −½ (s′ − μ)ᵀ P (s′ − μ),  P the processed precision of App. E.1.4.2
    mixture ("mixture"):   r = log Σ_m w_m exp(−½ (s′ − μ_m)ᵀ P (s′ − μ_m)), modes fitted from labelled examples
    conditional (Eqs. 5.5, 5.6, E.1), one p_i(s | s_f) per subtask i of M, from example pairs (s, s_f):
        μ̄_i(s_f) = μ_s + Σ_ssf Σ_sfsf⁻¹ (s_f − μ_sf),   P_i processed from Σ̄_i = Σ_ss − Σ_ssf Σ_sfsf⁻¹ Σ_sfs
    policy and Q input [s; μ̄_i(s_f); vec P_i] (the mixture: [s; w; μ_1..M; vec P], constant)
Relabelling (Alg. 6 with App. E.1.4.1's fractions), per sampled transition (s, a, s′, s_f, i):
    future_fraction        s_f ← s_h, a later state of the episode      (relabels μ̄: ω′ = h_i(s_h))
    distribution_fraction  s_f ← a fresh final state from the task      (Table E.1's training distribution)
    each relabelled row    i ← a uniform subtask                        (Σ′ of a random inferred task)
    ``relabel_mean = False`` keeps s_f and relabels only i (the same share of rows); ``relabel_covariance = False``
    keeps i; both False: no relabelling (Fig 5.5's ablations). The reward is recomputed for the relabelled ω.
Exploration (App. E.1.4.1): a ``sequential_fraction`` of the episodes visits every subtask in a random order for H/M
steps each, the others pursue one random subtask throughout (optionally of the first k only: App. E.1.3's
off-policy variant); s_f is the task's own goal of the episode.
Evaluation: the task announces the subtask in focus (Flat World's ``subtask`` observation: each in turn for H/M
steps), and the agent conditions on p_i(s | s_f) for it, deterministically.
SAC (Table E.3): [400, 300], τ 0.001, γ 0.99, one batch per env step. The spec's choices give what the thesis
leaves open: the reward on s′ (Alg. 6 writes s_t, which no action changes) and the mixture's labelled fit.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from ..envs.goal_distributions import (
    ConditionalGoal,
    MixtureGoal,
    fit_mixture,
    split_example_pairs,
)
from ..envs.goal_sets import GOAL_SETS, load_goal_set
from .core.offpolicy import Episode, Learner, OffPolicyConfig, OffPolicyGoalMethod, PolicyAgent
from .core.replay import Batch, EpisodeReplayBuffer, RelabelConfig, Strategy
from .core.sac import SACConfig

EXAMPLE_NOISE_SEED = 5100  # any constant: the noise Table E.2 adds to the examples before a fit


@dataclass
class DisCoConfig(OffPolicyConfig):
    # "conditional": Conditional DisCo's p_i(s | s_f) per subtask (Fig 5.5); "mixture": one fixed mixture (Fig 5.4).
    family: Literal["conditional", "mixture"] = "conditional"
    # The goal set of examples (envs/goal_sets.py): pairs (s, s_f) in subtask blocks, or states for a mixture
    # (example k shows mode k mod M, as flat_world_gmm's do).
    examples: str = "flat_world_objects"
    components: int = 4  # M: subtasks (conditional) or modes (mixture)
    example_noise_std: float = 0.01  # Table E.2, Flat World and Sawyer (0.1 for IKEA)
    future_fraction: float = 0.4  # App. E.1.4.1
    distribution_fraction: float = 0.4  # App. E.1.4.1
    relabel_mean: bool = True
    relabel_covariance: bool = True
    sequential_fraction: float = 0.5  # App. E.1.4.1: half the rollouts switch subtasks in sequence
    # Explore with the first k components only, 0 for all (App. E.1.3's off-policy variant: 4 of 10); training
    # relabels over all of them.
    exploration_components: int = 0
    relabel: RelabelConfig = field(default_factory=RelabelConfig)  # unused: DisCo relabels its ω itself
    sac: SACConfig = field(default_factory=lambda: SACConfig(batch_size=2048))  # Table E.3: batch 2048

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.family not in ("conditional", "mixture"):
            raise ValueError(f"DisCo's family must be 'conditional' or 'mixture', got {self.family!r}")
        if self.examples not in GOAL_SETS:
            raise ValueError(f"examples must name a goal set; known sets: {sorted(GOAL_SETS)}, got {self.examples!r}")
        if isinstance(self.components, bool) or not isinstance(self.components, int) or self.components < 1:
            raise ValueError(f"components (subtasks or modes) must be a positive integer, got {self.components!r}")
        for name in ("future_fraction", "distribution_fraction", "sequential_fraction"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.future_fraction + self.distribution_fraction > 1.0 + 1e-9:
            raise ValueError(
                f"future_fraction + distribution_fraction must be at most 1, got "
                f"{self.future_fraction} + {self.distribution_fraction}"
            )
        if not 0 <= self.exploration_components <= self.components:
            raise ValueError(
                f"exploration_components must be in 0 .. components = {self.components} (0: all), got "
                f"{self.exploration_components}"
            )
        if not self.example_noise_std >= 0.0:
            raise ValueError(f"example_noise_std must be >= 0, got {self.example_noise_std}")
        if any(self.relabel.fractions().values()):
            raise ValueError(
                "DisCo relabels its goal distributions through future_fraction, distribution_fraction, relabel_mean "
                f"and relabel_covariance; leave relabel empty, got {self.relabel.fractions()}"
            )
        if self.family == "mixture" and (self.future_fraction or self.distribution_fraction):
            raise ValueError(
                "a mixture is one fixed goal distribution with no mean to relabel: set future_fraction = "
                "distribution_fraction = 0"
            )


class GoalContexts:
    """DisCo's goal distributions as stored contexts c = [anchor; one-hot of the component] (the anchor is s_f for
    the conditional family, zeros for the fixed mixture), the parameters ω the networks see, and r(s; c), batched."""

    def __init__(self, state_dim: int, conditionals: list[ConditionalGoal] | None, mixture: MixtureGoal | None):
        self.state_dim = state_dim
        self.conditionals, self.mixture = conditionals, mixture
        self.components = len(conditionals) if conditionals is not None else 1
        self.dim = state_dim + self.components
        if conditionals is not None:
            self._precisions = np.stack([goal.precision for goal in conditionals])
            self.feature_dim = state_dim + state_dim**2
        else:
            assert mixture is not None
            self._parameters = np.concatenate([mixture.weights, mixture.means.ravel(), mixture.precision.ravel()])
            self.feature_dim = len(self._parameters)

    def context(self, anchor: np.ndarray, component: int) -> np.ndarray:
        return np.concatenate([np.asarray(anchor, np.float64), np.eye(self.components)[component]])

    def split(self, contexts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        contexts = np.asarray(contexts, dtype=np.float64)
        if contexts.ndim != 2 or contexts.shape[1] != self.dim:
            raise ValueError(f"DisCo contexts must be (B, {self.dim}) = [anchor; one-hot], got {contexts.shape}")
        return contexts[:, : self.state_dim], np.argmax(contexts[:, self.state_dim :], axis=1)

    def _means(self, anchors: np.ndarray, components: np.ndarray) -> np.ndarray:
        assert self.conditionals is not None
        means = np.empty_like(anchors)
        for index, goal in enumerate(self.conditionals):
            rows = components == index
            means[rows] = goal.means(anchors[rows])
        return means

    def features(self, contexts: np.ndarray) -> np.ndarray:
        """ω as the networks see it, (B, feature_dim) float32."""
        anchors, components = self.split(contexts)
        if self.conditionals is None:
            return np.tile(self._parameters, (len(anchors), 1)).astype(np.float32)
        precisions = self._precisions[components].reshape(len(anchors), -1)
        return np.concatenate([self._means(anchors, components), precisions], axis=1).astype(np.float32)

    def log_likelihood(self, states: np.ndarray, contexts: np.ndarray) -> np.ndarray:
        """r(s; c) for states (B, state_dim) and contexts (B, dim), float32."""
        anchors, components = self.split(contexts)
        states = np.asarray(states, dtype=np.float64)
        if self.conditionals is None:
            assert self.mixture is not None
            return self.mixture.log_likelihood(states).astype(np.float32)
        offsets = states - self._means(anchors, components)
        quadratic = np.einsum("bi,bij,bj->b", offsets, self._precisions[components], offsets)
        return (-0.5 * quadratic).astype(np.float32)


class DisCoReward:
    """The buffer's relabelling task: r(s′; c) from a stored achieved row [s′; one-hot] and a context, episodes that
    never terminate, and fresh contexts (the task's final states, uniform components) for the env source."""

    def __init__(self, contexts: GoalContexts, task: Any) -> None:
        self.contexts, self.task = contexts, task

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return self.contexts.log_likelihood(np.asarray(achieved_goal)[:, : self.contexts.state_dim], desired_goal)

    def compute_terminated(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return np.zeros(len(achieved_goal), dtype=bool)

    def sample_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        anchors = self.task.sample_goals(n, rng)
        return np.concatenate(
            [anchors, np.eye(self.contexts.components)[rng.integers(self.contexts.components, size=n)]], 1
        )


def fit_contexts(config: DisCoConfig, state_dim: int) -> GoalContexts:
    """The goal distributions from the configured examples (App. E.1.4.2), the examples' noise from a fixed seed: every
    run of a config fits the same distributions, so they are a function of the config, not of the run's state."""
    rng = np.random.default_rng(EXAMPLE_NOISE_SEED)
    examples = load_goal_set(config.examples)
    if config.family == "mixture":
        if examples.ndim != 2 or examples.shape[1] != state_dim:
            raise ValueError(
                f"a mixture's examples are states of the task ({state_dim} dimensions); goal set "
                f"{config.examples!r} has shape {examples.shape}"
            )
        modes = np.arange(len(examples)) % config.components
        return GoalContexts(state_dim, None, fit_mixture(examples, modes, config.example_noise_std, rng))
    pairs = split_example_pairs(examples, config.components, state_dim)
    conditionals = [ConditionalGoal.fit(s, s_f, config.example_noise_std, rng) for s, s_f in pairs]
    return GoalContexts(state_dim, conditionals, None)


class DisCoAgent(PolicyAgent):
    """Acts on [s; ω] with ω from the task's goal s_f and the subtask it announces (``subtask``), or the fixed
    mixture."""

    def __init__(self, learner: Learner, contexts: GoalContexts) -> None:
        super().__init__(learner)
        self._contexts = contexts

    def act(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        contexts = self._contexts
        if contexts.conditionals is None:
            context = contexts.context(np.zeros(contexts.state_dim), 0)
        else:
            if "subtask" not in observation:
                raise ValueError(
                    "Conditional DisCo conditions on the subtask in focus: the task's observation needs a 'subtask' "
                    f"one-hot of {contexts.components} entries (Flat World's); got keys {sorted(observation)}"
                )
            focus = np.asarray(observation["subtask"])
            if focus.shape != (contexts.components,):
                raise ValueError(f"observation 'subtask' must be a one-hot of {contexts.components}, got {focus.shape}")
            context = contexts.context(observation["desired_goal"], int(np.argmax(focus)))
        features = contexts.features(context[None])
        action = self._learner.act(observation["observation"][None], features, explore=False)
        return action[0].cpu().numpy().astype(np.float64)


class DisCo(OffPolicyGoalMethod):
    name = "disco"
    config_class = DisCoConfig

    def __init__(self, task_id: str, config: DisCoConfig, *, seed: int, device: str = "cpu") -> None:
        self.schedule = np.zeros(0, dtype=np.int64)  # the current episode's component per step (exploration_goal)
        super().__init__(task_id, config, seed=seed, device=device)

    def build_buffer(self) -> EpisodeReplayBuffer:
        state_dim = self.observation_box("observation").shape[0]
        if self.config.family == "conditional" and self.observation_box("desired_goal").shape != (state_dim,):
            raise ValueError(
                f"Conditional DisCo conditions on a goal state s_f: {self.task_id}'s desired_goal must be its state "
                f"({state_dim} dimensions), got {self.observation_box('desired_goal').shape}"
            )
        self.contexts = fit_contexts(self.config, state_dim)
        future = self.config.future_fraction if self.config.relabel_mean else 0.0
        return EpisodeReplayBuffer(
            None,
            capacity=self.config.buffer_capacity,
            max_episode_steps=self.horizon,
            observation_dim=state_dim,
            goal_dim=self.contexts.dim,
            action_dim=int(np.prod(self.action_space.shape)),
            relabel=RelabelConfig(future=future),
        )

    def relabelling_task(self) -> DisCoReward:
        return DisCoReward(self.contexts, self.task)

    def build_learner(self, observation_dim: int, goal_dim: int) -> Learner:
        return super().build_learner(observation_dim, self.contexts.feature_dim)

    # --- exploration: a component schedule per episode ------------------------------------------------------

    def exploration_goal(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        components = self.config.exploration_components or self.contexts.components
        if self.rng.random() < self.config.sequential_fraction:
            order = self.rng.permutation(components)
            self.schedule = order[np.minimum(np.arange(self.horizon + 1) * components // self.horizon, components - 1)]
        else:
            self.schedule = np.full(self.horizon + 1, self.rng.integers(components))
        if self.contexts.conditionals is None:
            return np.zeros(self.contexts.state_dim)
        return np.asarray(observation["desired_goal"], dtype=np.float64)

    def acting_goal(self, episode: Episode) -> np.ndarray:
        context = self.contexts.context(episode.goal, int(self.schedule[len(episode.actions)]))
        return self.contexts.features(context[None])[0]

    def store_episode(self, episode: Episode) -> None:
        states = episode.rows("observation")
        one_hot = np.eye(self.contexts.components)[self.schedule[: len(states)]]
        rows = {
            "observation": states,
            "achieved_goal": np.concatenate([states, one_hot], axis=1),
            "desired_goal": np.concatenate([np.tile(episode.goal, (len(states), 1)), one_hot], axis=1),
        }
        self.buffer.add_episode(rows, np.asarray(episode.actions))

    # --- training: relabel ω, recompute r ---------------------------------------------------------------------

    def training_batch(self) -> Batch:
        batch = self.buffer.sample(self.batch_size, self.rng)
        contexts = self.relabelled_contexts(batch)
        reward = self.contexts.log_likelihood(batch.next_observation, contexts)
        return dataclasses.replace(batch, desired_goal=self.contexts.features(contexts), reward=reward)

    def relabelled_contexts(self, batch: Batch) -> np.ndarray:
        """The batch's contexts after DisCo's relabelling (module docstring); the buffer already moved s_f to a later
        state on its ``future`` rows."""
        config, d, components = self.config, self.contexts.state_dim, self.contexts.components
        contexts = batch.desired_goal.astype(np.float64)
        if not (config.relabel_mean or config.relabel_covariance) or self.contexts.conditionals is None:
            return contexts
        future = batch.strategy == Strategy.FUTURE
        contexts[future, d:] = batch.achieved_goal[future, d:]  # the transition's own subtask, not the later step's
        draws = self.rng.random(len(contexts))
        if config.relabel_mean:
            others = 1.0 - config.future_fraction
            share = config.distribution_fraction / others if others > 0 else 0.0
            fresh = ~future & (draws < share)
            contexts[fresh, :d] = self.task.sample_goals(int(fresh.sum()), self.rng)
            relabelled = future | fresh
        else:
            relabelled = draws < config.future_fraction + config.distribution_fraction
        if config.relabel_covariance:
            contexts[relabelled, d:] = np.eye(components)[self.rng.integers(components, size=int(relabelled.sum()))]
        return contexts

    def agent(self) -> DisCoAgent:
        return DisCoAgent(self.learner, self.contexts)
