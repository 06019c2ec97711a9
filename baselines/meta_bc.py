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

from dataclasses import dataclass
from typing import ClassVar

from .core.context import ContextEncoder, kl_to_prior, sample_latent, transition_features
from .core.networks import TanhGaussianActor, adam
from .core.offline_meta import OfflineMetaConfig, OfflineMetaMethod


@dataclass
class MetaBCConfig(OfflineMetaConfig):
    policy_hidden_sizes: tuple[int, ...] = (300, 300, 300)  # Table E.4
    kl_weight: float = 0.1  # [NS]: PEARL's

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.kl_weight >= 0:
            raise ValueError(f"kl_weight must be >= 0, got {self.kl_weight}")


class MetaBC(OfflineMetaMethod):
    name = "meta-bc"
    config_class = MetaBCConfig
    checkpoint_attributes: ClassVar[tuple[str, ...]] = ("optimizer",)
    diagnostics = ("bc_loss", "kl")
    config: MetaBCConfig

    def __init__(self, task_id: str, config: MetaBCConfig, *, seed: int, device: str = "cpu") -> None:
        super().__init__(task_id, config, seed=seed, device=device)
        data, space = self.data, self.action_space
        self.encoder = ContextEncoder(
            data.transition_dim, config.latent_dim, config.encoder_hidden_sizes, generator=self.generator,
            device=device,
        )  # fmt: skip
        self.actor = TanhGaussianActor(
            data.state_dim, config.latent_dim, space.low, space.high, config.policy_hidden_sizes,
            generator=self.generator, device=device,
        )  # fmt: skip
        self.optimizer = adam([*self.encoder.parameters(), *self.actor.parameters()], config.lr)

    def _step(self) -> tuple[float, float]:
        config = self.config
        tasks = self.rng.integers(len(self.data.tasks), size=config.meta_batch)
        context = transition_features(*self.sample(config.context_size, tasks))
        states, actions, _, _ = self.sample(config.batch_size, tasks)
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
