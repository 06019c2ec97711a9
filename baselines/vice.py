"""VICE (Fu et al., 2018) with VICE-RAQ's action sampling (Singh et al., 2019) and mixup (Zhang et al., 2018): the
classifier-reward baseline of thesis Fig 5.4 (App. E.1.4.4), on SAC.

A classifier learns which states look like the K example states; its logit is the reward:
    D(s, a) = σ(f_θ(s) − log π(a | s, g))        positives: the examples, negatives: states s′ from the buffer,
                                                  a ~ π(·|s, g) for both (RAQ: the current policy's actions)
    loss    BCE(D(s̃, ã), ỹ) on mixup pairs s̃ = λ s_i + (1 − λ) s_j, ỹ = λ y_i + (1 − λ) y_j, λ ~ Beta(α, α)
            (pairs within the batch; ã sampled at s̃), so 30 positives do not overfit
    reward  r(s′) = f_θ(s′) = log p_θ(s′)        (the action term dropped, App. E.1.4.4), recomputed each batch
The phases alternate: after each episode ``classifier_updates`` classifier batches, then the next episode's SAC
updates (one per env step) train on rewards of the updated f_θ. No goal relabelling: the task has one goal (the
examples say what it is), which the policy also sees, as the SAC oracle does.
One stage of a multi-stage task (``subtask`` i of a pair set's ``components``; ``baselines/vice_stages.py``): the
examples are subtask i's pairs (s, s_f) and the classifier sees the goal, f_θ(s, s_f) (App. E.1.4.4: "the state
includes a goal"); negatives are (s′, the episode's s_f), the reward f_θ(s′, s_f).

The thesis states no classifier settings ([NS]); the defaults here are the spec's choices.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import torch
import torch.nn.functional as F

from ..envs.goal_distributions import split_example_pairs
from ..envs.goal_sets import GOAL_SETS, load_goal_set
from .core.networks import adam, materialise, mlp
from .core.offpolicy import Episode, OffPolicyConfig, OffPolicyGoalMethod
from .core.replay import Batch, RelabelConfig


@dataclass
class ClassifierSettings:
    """VICE's classifier settings, shared with the latent-variable DisCo's VICE on images (``disco_latent.py``)."""

    classifier_hidden_sizes: tuple[int, ...] = (64, 64)  # [NS]
    classifier_lr: float = 1e-3  # [NS]
    classifier_batch_size: int = 128  # [NS] half positives, half buffer states
    classifier_updates: int = 10  # [NS] classifier batches after each episode
    mixup_alpha: float = 1.0  # [NS] λ ~ Beta(α, α); 0 turns mixup off

    def check_classifier_settings(self) -> None:
        if self.classifier_batch_size < 2 or self.classifier_batch_size % 2:
            raise ValueError(f"classifier_batch_size must be an even number >= 2, got {self.classifier_batch_size}")
        if self.classifier_updates < 0 or not self.classifier_lr > 0 or self.mixup_alpha < 0:
            raise ValueError("classifier_updates and mixup_alpha must be >= 0 and classifier_lr > 0")


def mixup_classifier_step(
    classifier: torch.nn.Module,
    optimiser: torch.optim.Optimizer,
    inputs: np.ndarray,
    labels: np.ndarray,
    *,
    state_dim: int,
    goals: np.ndarray | None,
    actor: Any,
    settings: ClassifierSettings,
    rng: np.random.Generator,
    generator: torch.Generator,
    device: str,
) -> float:
    """One BCE step of D(s, a) = σ(f(s) − log π(a | s, g)) on mixup pairs of ``inputs`` (rows [s; …]) and their
    ``labels``, a ~ π(·|s̃, g) at each mixed input (RAQ); ``goals`` are the policy's goals per row, or None for the
    mixed inputs' own columns after the state (a VICE stage's s_f). Returns the loss."""
    if settings.mixup_alpha > 0:
        weights = rng.beta(settings.mixup_alpha, settings.mixup_alpha, size=len(inputs))
        partners = rng.permutation(len(inputs))
        inputs = weights[:, None] * inputs + (1 - weights[:, None]) * inputs[partners]
        labels = weights * labels + (1 - weights) * labels[partners]
    inputs_t = torch.as_tensor(inputs, dtype=torch.float32, device=device)
    goals = inputs[:, state_dim:] if goals is None else goals
    with torch.no_grad():
        _, log_pi = actor.sample(
            inputs_t[:, :state_dim], torch.as_tensor(goals, dtype=torch.float32, device=device), generator
        )
    logits = classifier(inputs_t).squeeze(-1) - log_pi
    loss = F.binary_cross_entropy_with_logits(logits, torch.as_tensor(labels, dtype=torch.float32, device=device))
    optimiser.zero_grad()
    loss.backward()
    optimiser.step()
    return float(loss.detach())


@dataclass
class VICEConfig(ClassifierSettings, OffPolicyConfig):
    examples: str = "flat_world_gmm"  # the goal set of example states (envs/goal_sets.py)
    # -1: the examples are states of one task; i >= 0: they are a pair set of ``components`` subtask blocks and this
    # VICE learns subtask i, its classifier on [s; s_f] (the module docstring).
    subtask: int = -1
    components: int = 1
    relabel: RelabelConfig = field(default_factory=RelabelConfig)  # one fixed goal: nothing to relabel

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.examples not in GOAL_SETS:
            raise ValueError(f"examples must name a goal set; known sets: {sorted(GOAL_SETS)}, got {self.examples!r}")
        self.check_classifier_settings()
        if isinstance(self.components, bool) or not isinstance(self.components, int) or self.components < 1:
            raise ValueError(f"components must be a positive integer, got {self.components!r}")
        if not -1 <= self.subtask < self.components:
            raise ValueError(
                f"subtask must be -1 (one task) or in 0 .. components - 1 = {self.components - 1}, got {self.subtask}"
            )


class VICE(OffPolicyGoalMethod):
    name = "vice"
    config_class = VICEConfig
    checkpoint_attributes: ClassVar[tuple[str, ...]] = ("classifier", "classifier_optimiser", "classifier_generator")

    def __init__(self, task_id: str, config: VICEConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        state_dim = self.observation_box("observation").shape[0]
        examples = load_goal_set(config.examples)
        self.goal_conditioned = config.subtask >= 0
        if self.goal_conditioned:
            goal_dim = self.observation_box("desired_goal").shape[0]
            if goal_dim != state_dim:
                raise ValueError(
                    f"a VICE stage needs goal states s_f: {self.task_id}'s goal has {goal_dim} dimensions, its state "
                    f"{state_dim}"
                )
            states, finals = split_example_pairs(examples, config.components, state_dim)[config.subtask]
            examples = np.concatenate([states, finals], axis=1)  # the classifier's inputs [s; s_f]
        elif examples.ndim != 2 or examples.shape[1] != state_dim:
            raise ValueError(
                f"VICE's examples are states of the task ({state_dim} dimensions); goal set {config.examples!r} has "
                f"shape {examples.shape}"
            )
        self.examples = examples
        self.classifier = mlp([examples.shape[1], *config.classifier_hidden_sizes, 1])
        materialise(self.classifier, self.generator, torch.device(self.device))
        self.classifier_optimiser = adam(self.classifier.parameters(), config.classifier_lr)
        self.classifier_generator = torch.Generator().manual_seed(seed + 1)  # RAQ's action draws

    def logits(self, inputs: torch.Tensor) -> torch.Tensor:
        """f_θ of classifier inputs (B, d): states, or [s; s_f] for a stage; (B,)."""
        return self.classifier(inputs).squeeze(-1)

    def classifier_inputs(self, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """What the classifier sees of states and the goals they were reached under: [s; s_f] for a stage, else s."""
        return np.concatenate([states, goals], axis=1) if self.goal_conditioned else states

    def training_batch(self) -> Batch:
        batch = self.buffer.sample(self.batch_size, self.rng)
        inputs = self.classifier_inputs(batch.next_observation, batch.desired_goal)
        with torch.no_grad():
            reward = self.logits(torch.as_tensor(inputs, dtype=torch.float32, device=self.device)).cpu().numpy()
        return dataclasses.replace(batch, reward=reward.astype(np.float32))

    def end_episode(self, episode: Episode) -> None:
        if self.env_steps < self.config.warmup_steps:
            return
        for _ in range(self.config.classifier_updates):
            self.last_diagnostics = {**self.last_diagnostics, **self.classifier_update()}

    def classifier_update(self) -> dict[str, float]:
        """One mixup batch of example (label 1) and buffer (label 0) states through D(s, a) = σ(f(s) − log π(a|s, g))."""
        half, rng = self.config.classifier_batch_size // 2, self.rng
        negatives = self.buffer.sample(half, rng)
        inputs = np.concatenate(
            [
                self.examples[rng.integers(len(self.examples), size=half)],
                self.classifier_inputs(negatives.next_observation, negatives.desired_goal),
            ]
        )
        labels = np.concatenate([np.ones(half), np.zeros(half)])
        state_dim = negatives.next_observation.shape[1]
        # RAQ's action term at each (mixed) input: a stage's goals are the inputs' own s_f, else the task's one goal
        goals = None if self.goal_conditioned else np.concatenate([negatives.desired_goal] * 2)
        learner: Any = self.learner  # SAC's, whose actor samples
        loss = mixup_classifier_step(
            self.classifier, self.classifier_optimiser, inputs, labels, state_dim=state_dim, goals=goals,
            actor=learner.actor, settings=self.config, rng=rng, generator=self.classifier_generator,
            device=self.device,
        )  # fmt: skip
        with torch.no_grad():
            example_logit = float(
                self.logits(torch.as_tensor(self.examples, dtype=torch.float32, device=self.device)).mean()
            )
        return {"classifier_loss": loss, "example_logit": example_logit}
