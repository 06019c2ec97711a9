"""DISCERN (Warde-Farley et al. 2018, "Unsupervised Control Through Non-Parametric Discriminative Rewards"): the
"DISCERN" baseline of thesis Fig 2.4 (§2.3.5) on the shared SAC learner, and its image version for Fig 3.14.

A unit-normalised goal embedding ξ(x) = e_φ(x) / ‖e_φ(x)‖ (an MLP on achieved goals) scores a state s against its
goal g among K decoy goals d_1..d_K, with inverse temperature β:

    q_φ(g | s) = exp(β ξ(s)ᵀξ(g)) / [ exp(β ξ(s)ᵀξ(g)) + Σ_k exp(β ξ(s)ᵀξ(d_k)) ]
    discriminator loss  −mean log q_φ(g | s)            over the hindsight rows (goals achieved later)
    reward              r = max(0, log q_φ(g | s) + log(K + 1))

so r > 0 exactly when the discriminator finds the goal more likely than chance, 1/(K + 1). One update on a replay
batch (s_t, a_t, s_{t+1}, g), with HER ``future`` relabelling (80%):

    1. with s = f(s_{t+1}) compute q_φ, the discriminator loss and r (no gradient);
    2. SAC's critic, actor and α steps with r in place of the buffer's reward (``baselines/core/sac.py``);
    3. one Adam step of the discriminator (gradient from the parameters before the update).

The reward comes from the current discriminator inside the update, never from the buffer (whose rewards are zeros).
The decoys of row i are the next achieved goals of rows i+1..i+K (cyclically), so K < batch size.

``DISCERNImages`` (registry "discern-images", Fig 3.14's "DISCERN (full method)") adds DISCERN's goal proposal,
DISCERN-g's buffer of past observations (``baselines/discern_g.py``), in Skew-Fit's RIG loop, with this reward on
the VAE's latents in place of RIG's latent distance. The choices where the paper and the thesis are silent are
listed in the specs that run DISCERN (fig-2.4, fig-b.2, fig-3.14).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from .core.networks import adam, materialise, mlp
from .core.offpolicy import OffPolicyConfig, OffPolicyGoalMethod
from .core.replay import Strategy, TensorBatch
from .core.rewards import DistanceReward
from .core.sac import SAC
from .discern_g import DISCERNGoalsConfig, GoalBufferGoals
from .skewfit import SkewFit, UnskewedTraining

# Goal sources whose goal is a state achieved later in (or anywhere in) the row's own episode.
HINDSIGHT_STRATEGIES = (Strategy.FUTURE, Strategy.FINAL, Strategy.EPISODE)


@dataclass
class DISCERNConfig(OffPolicyConfig):
    # [NS] number of decoy goals K per row (drawn from the other rows of the batch).
    num_decoys: int = 15
    # [NS] β of the softmax over cosine similarities; None means K + 1.
    inverse_temperature: float | None = None
    # [NS] goal embedding e_φ: MLP on the achieved goal, then unit-normalised.
    embedding_hidden_sizes: tuple[int, ...] = (64, 64)
    embedding_dim: int = 32
    discriminator_lr: float = 1e-3

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.learner != "sac":
            raise ValueError(
                f"DISCERN here uses the thesis's shared SAC base: learner must be 'sac', got {self.learner!r}"
            )
        batch_size = self.sac.batch_size
        if (
            isinstance(self.num_decoys, bool)
            or not isinstance(self.num_decoys, int)
            or not 1 <= self.num_decoys < batch_size
        ):
            raise ValueError(
                f"num_decoys must be an integer in [1, {batch_size - 1}] (decoys are other rows of "
                f"the batch of {batch_size}), got {self.num_decoys!r}"
            )
        if self.inverse_temperature is not None and not self.inverse_temperature > 0:
            raise ValueError(
                f"inverse_temperature must be positive or None (meaning num_decoys + 1), got {self.inverse_temperature}"
            )
        if not self.discriminator_lr > 0:
            raise ValueError(f"discriminator_lr must be positive, got {self.discriminator_lr}")
        if isinstance(self.embedding_dim, bool) or not isinstance(self.embedding_dim, int) or self.embedding_dim < 1:
            raise ValueError(f"embedding_dim must be a positive integer, got {self.embedding_dim!r}")
        self.embedding_hidden_sizes = tuple(int(size) for size in self.embedding_hidden_sizes)
        hindsight = {name: getattr(self.relabel, name) for name in ("future", "final", "episode")}
        if not sum(hindsight.values()) > 0:
            raise ValueError(
                f"DISCERN trains its discriminator on hindsight goals: one of relabel.future, "
                f"relabel.final, relabel.episode must be positive, got {hindsight}"
            )

    @property
    def beta(self) -> float:
        return float(self.num_decoys + 1) if self.inverse_temperature is None else float(self.inverse_temperature)


class GoalEmbedding(torch.nn.Module):
    """ξ(x) = e_φ(x) / ‖e_φ(x)‖ on achieved goals (and desired goals, which live in the same space)."""

    def __init__(
        self,
        goal_dim: int,
        hidden_sizes: tuple[int, ...],
        embedding_dim: int,
        *,
        generator: torch.Generator,
        device: torch.device | str,
    ) -> None:
        super().__init__()
        self.net = mlp([goal_dim, *hidden_sizes, embedding_dim])
        materialise(self.net, generator, torch.device(device))

    def forward(self, goal: torch.Tensor) -> torch.Tensor:
        return F.normalize(self.net(goal), dim=-1)


def goal_logits(
    embedding: GoalEmbedding, state: torch.Tensor, goal: torch.Tensor, num_decoys: int, beta: float
) -> torch.Tensor:
    """β ξ(s)ᵀξ(candidate) for the true goal (column 0) and the K decoys (columns 1..K), shape (B, K + 1).

    Row i's decoys are the states of rows i+1..i+K (mod B): independent buffer draws other than row i."""
    state_and_goal = embedding(torch.cat([state, goal]))
    state_embedding, goal_embedding = state_and_goal.split(len(state))
    decoy_rows = (
        torch.arange(len(state), device=state.device)[:, None] + torch.arange(1, num_decoys + 1, device=state.device)
    ) % len(state)
    true_goal = (state_embedding * goal_embedding).sum(dim=-1, keepdim=True)
    # All state pairs at once, then the decoys picked out: faster (forward, backward and step) than gathering the
    # (B, K, d) decoy embeddings first.
    decoys = (state_embedding @ state_embedding.T).gather(1, decoy_rows)
    return beta * torch.cat([true_goal, decoys], dim=1)


def clipped_log_likelihood_reward(logits: torch.Tensor) -> torch.Tensor:
    """max(0, log q(g | s) + log(K + 1)) from :func:`goal_logits`: 0 unless the goal beats chance."""
    log_likelihood = torch.log_softmax(logits, dim=-1)[:, 0]
    return (log_likelihood + math.log(logits.shape[-1])).clamp(min=0.0)


class DISCERNLearner(SAC):
    """SAC on the discriminator's clipped log-likelihood reward, with the discriminator trained alongside."""

    def __init__(self, discern: DISCERNConfig, *sac_arguments: Any, **sac_keywords: Any) -> None:
        """``discern``: the method's settings; then :class:`SAC`'s arguments (its config included)."""
        self.discern = discern
        super().__init__(*sac_arguments, **sac_keywords)

    def set_up(self, generator: torch.Generator) -> None:
        super().set_up(generator)
        discern = self.discern
        self.embedding = GoalEmbedding(
            self.goal_dim,
            discern.embedding_hidden_sizes,
            discern.embedding_dim,
            generator=generator,
            device=self.device,
        )
        self.embedding_optimizer = adam(self.embedding.parameters(), discern.discriminator_lr)
        self._hindsight_codes = torch.tensor([int(code) for code in HINDSIGHT_STRATEGIES], device=self.device)

    def logits(self, batch: TensorBatch) -> torch.Tensor:
        """Discriminator logits of each row's next achieved goal against its goal and K decoys."""
        return goal_logits(
            self.embedding, batch.next_achieved_goal, batch.desired_goal, self.discern.num_decoys, self.discern.beta
        )

    def hindsight_rows(self, batch: TensorBatch) -> torch.Tensor:
        """1.0 for rows whose goal was achieved in their own episode (the discriminator's training pairs)."""
        return torch.isin(batch.strategy, self._hindsight_codes).float()

    @staticmethod
    def discriminator_loss(logits: torch.Tensor, hindsight: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(−mean log q(g | s), fraction of rows whose goal scores above every decoy), both over hindsight rows."""
        count = hindsight.sum().clamp(min=1.0)
        negative_log_likelihood = -torch.log_softmax(logits, dim=-1)[:, 0]
        identified = (logits[:, 0] > logits[:, 1:].max(dim=-1).values).float()
        return (negative_log_likelihood * hindsight).sum() / count, (identified * hindsight).sum().detach() / count

    def update(self, batch: TensorBatch) -> dict[str, float]:
        logits = self.logits(batch)
        hindsight = self.hindsight_rows(batch)
        loss, accuracy = self.discriminator_loss(logits, hindsight)
        value = float(loss.detach())
        if not math.isfinite(value):
            raise FloatingPointError(f"DISCERN discriminator_loss is {value}. No parameter was changed.")
        reward = clipped_log_likelihood_reward(logits.detach())
        diagnostics = super().update(dataclasses.replace(batch, reward=reward))
        if bool(hindsight.any()):  # a step on a zero gradient would still move Adam's parameters
            self.embedding_optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.embedding_optimizer.step()
        diagnostics.update(
            discriminator_loss=value, discriminator_accuracy=float(accuracy), discern_reward=float(reward.mean())
        )
        return diagnostics

    def _parts(self) -> dict[str, Any]:
        return {**super()._parts(), "embedding": self.embedding, "embedding_optimizer": self.embedding_optimizer}


class DISCERN(OffPolicyGoalMethod):
    """DISCERN's learned reward on the shared off-policy loop: episodes aim at the task's goal, HER ``future``."""

    name = "discern"
    config_class = DISCERNConfig
    sac_learner = DISCERNLearner

    def relabelling_task(self) -> Any:
        # The learner computes every reward from its discriminator; zeros keep the task's reward out of it.
        return DistanceReward(self.task, np.zeros_like)


@dataclass
class DISCERNImagesConfig(DISCERNGoalsConfig):
    # The discriminator's settings, as DISCERNConfig's ([NS] there).
    num_decoys: int = 15
    inverse_temperature: float | None = None
    embedding_hidden_sizes: tuple[int, ...] = (64, 64)
    embedding_dim: int = 32
    discriminator_lr: float = 1e-3

    def discriminator(self) -> DISCERNConfig:
        """The discriminator's settings as ``DISCERNLearner`` reads them (its own validation included); ``beta``
        there is DISCERN's inverse temperature, not the VAE's β."""
        return DISCERNConfig(
            sac=self.sac,
            relabel=self.relabel,
            num_decoys=self.num_decoys,
            inverse_temperature=self.inverse_temperature,
            embedding_hidden_sizes=self.embedding_hidden_sizes,
            embedding_dim=self.embedding_dim,
            discriminator_lr=self.discriminator_lr,
        )

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.learner != "sac":
            raise ValueError(
                f"DISCERN's reward is learned inside SAC's update: learner must be 'sac', got {self.learner!r}"
            )
        self.discriminator()  # its checks (decoys fewer than the batch, a positive future fraction)


def discern_images_learner(config: DISCERNImagesConfig, *sac_arguments: Any, **sac_keywords: Any) -> DISCERNLearner:
    """DISCERN's learner with the discriminator's settings of ``config`` (RIG builds it on latents: policy, Q and ξ)."""
    return DISCERNLearner(config.discriminator(), *sac_arguments, **sac_keywords)


# DISCERN on images: DISCERN-g's goal buffer and the discriminator's reward on VAE latents (module docstring).
DISCERNImages = SkewFit.variant(
    "discern-images",
    DISCERNImagesConfig,
    __name__,
    parts={"goal_proposer": GoalBufferGoals, "vae_training": UnskewedTraining, "sac_learner": discern_images_learner},
)
