"""Meta behaviour cloning, Fig 5.10's baseline (thesis §5.2.5: "PEARL-style task inference, but the actor maximises
log π(a | s, z) on the dataset"), trained offline on a task family's dataset (``benchmark/offline_data.py``).

Each gradient step (Table E.4's sizes), for ``meta_batch`` train tasks i drawn uniformly:
    c_i   ``context_size`` transitions of task i            (the encoder's history, ``core/context.py``)
    z_i ~ q_φ(z | c_i)                                        (reparameterised: the cloning loss trains the encoder)
    loss  = −mean_i mean_{(s, a) ~ D_i} log π_θ(a | s, z_i) + β · mean_i KL(q_φ(z | c_i) ‖ N(0, I))
          with ``batch_size`` (s, a) of task i, drawn apart from c_i; one Adam step on θ and φ.
Evaluation adapts by PEARL's posterior sampling (``ContextAgent``): z from the prior in the first episode, then from
q_φ(z | the test task's history so far); the policy's mean within an episode. One budget unit is one gradient step.
The thesis states no KL weight for it ([NS]); β = 0.1 is PEARL's.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from ..benchmark import offline_data
from ..benchmark.interfaces import Method
from .core.context import ContextAgent, ContextEncoder, OfflineTasks, kl_to_prior, sample_latent, transition_features
from .core.networks import TanhGaussianActor, adam
from .core.state import declared_state, load_declared_state


@dataclass
class MetaBCConfig:
    dataset: str = "point-direction-scripted"  # an offline_data recipe for the task's family
    latent_dim: int = 5  # Table E.4: d_z = 5
    encoder_hidden_sizes: tuple[int, ...] = (200, 200, 200)  # Table E.4
    policy_hidden_sizes: tuple[int, ...] = (300, 300, 300)  # Table E.4
    meta_batch: int = 4  # Table E.4: tasks per gradient step
    context_size: int = 64  # Table E.4: the encoder's batch of transitions per task
    batch_size: int = 256  # Table E.4: the RL batch, per task
    kl_weight: float = 0.1  # [NS]: PEARL's
    lr: float = 3e-4  # Table E.4

    def __post_init__(self) -> None:
        for name in ("latent_dim", "meta_batch", "context_size", "batch_size"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        if not self.lr > 0 or not self.kl_weight >= 0:
            raise ValueError(f"need lr > 0 and kl_weight >= 0, got {self.lr}, {self.kl_weight}")
        offline_data.recipe_for(self.dataset)  # an unknown dataset is an error naming the valid ones


class MetaBC(Method):
    name = "meta-bc"
    config_class = MetaBCConfig
    budget_unit = "iterations"
    task_kinds = frozenset({"state"})
    checkpoint_attributes: ClassVar[tuple[str, ...]] = ("encoder", "actor", "optimizer", "rng", "generator", "steps")
    config: MetaBCConfig

    def __init__(self, task_id: str, config: MetaBCConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        recipe = offline_data.recipe_for(config.dataset)
        base_task = task_id.replace("-smoke-", "-")
        if recipe.task_id != base_task:
            raise ValueError(
                f"dataset {config.dataset!r} was made on {recipe.task_id}, not {base_task}: a dataset of another task "
                f"family; datasets: {sorted(offline_data.RECIPES)}"
            )
        self.data = OfflineTasks(*self._episodes(config.dataset))
        env = gym.make(task_id)
        action_space = env.action_space
        env.close()
        assert isinstance(action_space, gym.spaces.Box)
        self.generator = torch.Generator().manual_seed(seed)
        self.encoder = ContextEncoder(
            self.data.transition_dim, config.latent_dim, config.encoder_hidden_sizes, generator=self.generator,
            device=device,
        )  # fmt: skip
        self.actor = TanhGaussianActor(
            self.data.state_dim, config.latent_dim, action_space.low, action_space.high, config.policy_hidden_sizes,
            generator=self.generator, device=device,
        )  # fmt: skip
        self.optimizer = adam([*self.encoder.parameters(), *self.actor.parameters()], config.lr)
        self.rng = np.random.default_rng(seed)
        self.steps = 0

    @staticmethod
    def _episodes(dataset: str) -> tuple[list[Any], np.ndarray]:
        minari_dataset, tasks = offline_data.load(dataset)
        return list(minari_dataset.iterate_episodes()), tasks

    @property
    def progress(self) -> int:
        return self.steps

    def train(self, units: int) -> dict[str, float]:
        bc_loss, kl = np.mean([self._step() for _ in range(units)], axis=0)
        return {"bc_loss": float(bc_loss), "kl": float(kl)}

    def _step(self) -> tuple[float, float]:
        config = self.config
        tasks = self.rng.integers(len(self.data.tasks), size=config.meta_batch)
        context = transition_features(*self.data.sample(tasks, config.context_size, self.rng)).to(self.device)
        states, actions, _, _ = (part.to(self.device) for part in self.data.sample(tasks, config.batch_size, self.rng))
        mean, variance = self.encoder.posterior(context)
        latent = sample_latent(mean, variance, self.generator)[:, None].expand(-1, config.batch_size, -1)
        bc_loss = -self.actor.log_prob(states, latent, actions).mean()
        kl = kl_to_prior(mean, variance).mean()
        loss = bc_loss + config.kl_weight * kl
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        self.steps += 1
        return float(bc_loss.detach()), float(kl.detach())

    def agent(self) -> ContextAgent:
        actor = copy.deepcopy(self.actor)
        return ContextAgent(actor.mean_action, copy.deepcopy(self.encoder), seed=0)

    def state_dict(self) -> dict[str, Any]:
        return declared_state(self)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_declared_state(self, state)
