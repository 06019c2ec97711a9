"""The goal GAN of AutoGoal GAN (Held, Geng, Florensa and Abbeel 2018, "Automatic Goal Generation for
Reinforcement Learning Agents"), on goal vectors of any dimension.

Held et al. propose goals of intermediate difficulty (GOID): goals g whose success rate under the current policy,
R^g(π), lies in [R_min, R_max]. A generator G(z), z ~ N(0, I), is trained as a least-squares GAN (LSGAN, Mao et
al.) whose discriminator D sees *labelled* goals: y_g = 1 for a GOID goal, 0 otherwise. With constants a = −1,
b = 1 and c:

* discriminator: min_D  E_g[ y_g (D(g) − b)² + (1 − y_g)(D(g) − a)² ] + E_z[ (D(G(z)) − a)² ];
* generator:     min_G  E_z[ (D(G(z)) − c)² ].

So D learns to score good goals b and bad or generated ones a, and G moves its samples to where D scores high.
The paper states c = 0 (Mao et al.'s −1/1/0 coding, as we recall it); the authors' code (rllab-curriculum's
``curriculum/gan/gan.py``, read, not copied) trains G with c = 1, the good label, and so does the default here
([NS], measured): with c = 0, G is content wherever D is undecided, so a generator covering part of the good goals
stays there. Fitting 100 points of a 4-D Gaussian (the initialisation of ``autogoal_gan.py``: all labelled good),
2,000 iterations, three seeds, the generated goals' std was 0.27-0.68 of the data's with c = 0 and 0.69-0.87
with c = 1, their mean off by at most 1.3-1.9 and 0.26-0.73 data stds.

This module is the generic part, independent of what a goal is (XY positions of a state-based task or VAE latents
of a visual one, ``baselines/autogoal_gan.py``):

* :class:`GoalGANConfig` and :class:`GoalGAN`: the networks, ``sample``, ``train`` on labelled goals, state;
* :func:`label_intermediate_difficulty`: the GOID labels of goals from their success rates;
* :class:`GoalReplay`: the paper's buffer of old goals, replayed so the policy does not forget them.

Goal box. Generated goals are ``centre + scale · tanh(h)`` (the paper's generator ends in a tanh scaled to the
goal space's bounds) and the discriminator sees ``(g − centre) / scale``, so both networks work on unit-scale
inputs whatever the goal units; ``set_goal_box`` moves the box (e.g. after a VAE's latent space changes).

Values the paper leaves to its code or does not give ([NS]) and what is used: generator [256, 256] and
discriminator [128, 128] ReLU MLPs, noise dimension 4 (the authors' launch scripts); Adam with lr 1e-3 (one of
the authors' settings; their default is RMSProp 1e-3) and β₁ = 0.5 (the usual GAN setting); one discriminator
step then one generator step per iteration, on minibatches of 256 labelled goals (drawn with replacement) and 256
generated ones (the authors: 200 discriminator and 10 generator steps per round, batch 64 or 128). The batch size
is the value measured to keep G from collapsing on a toy problem (good goals on a ring in [−1, 1]², 19% of the
labelled goals, 500 iterations): with 64 or 128, some seeds put all generated goals in one or two of eight
angular sectors; with 256 (and c = 0 or 1), most seeds covered all eight. ``sample``'s ``noise``
perturbs generated goals with Gaussian noise, as the authors' ``sample_states_with_noise`` does.

Randomness: network initialisation and every noise draw of ``train`` come from the GAN's own CPU
``torch.Generator`` (in its state); ``sample`` draws from it too unless the caller passes a numpy generator for
the noise (then the GAN's generator is untouched, so e.g. a fixed-seed recording does not disturb training).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from .networks import materialise, mlp, restore, snapshot, standard_normal


@dataclass
class GoalGANConfig:
    generator_sizes: Sequence[int] = (256, 256)  # [NS] hidden layers of G (the authors' code, as recalled)
    discriminator_sizes: Sequence[int] = (128, 128)  # [NS] hidden layers of D (the authors' code, as recalled)
    noise_dim: int = 4  # [NS] the authors' noise size
    lr: float = 1e-3  # [NS] Adam, both networks
    beta1: float = 0.5  # [NS] Adam's β₁, the usual GAN value
    batch_size: int = 256  # [NS] labelled goals (and as many generated ones) per iteration; see the docstring
    bad_target: float = -1.0  # the paper's a: D's target for bad and generated goals
    good_target: float = 1.0  # the paper's b: D's target for good (GOID) goals
    generator_target: float = 1.0  # c, the score G wants D to give its goals: [NS] the authors' code's 1 (see above)

    def __post_init__(self) -> None:
        for name in ("generator_sizes", "discriminator_sizes"):
            sizes = tuple(int(size) for size in getattr(self, name))
            if not sizes or min(sizes) < 1:
                raise ValueError(f"{name} must be one or more positive integers, got {list(getattr(self, name))}")
            setattr(self, name, sizes)
        for name in ("noise_dim", "batch_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be a positive integer, got {getattr(self, name)}")
        if not self.lr > 0 or not 0.0 <= self.beta1 < 1.0:
            raise ValueError(f"need lr > 0 and beta1 in [0, 1), got lr {self.lr} and beta1 {self.beta1}")
        if not self.bad_target < self.good_target:
            raise ValueError(
                f"the bad target a must be below the good target b, got a = {self.bad_target} and "
                f"b = {self.good_target}"
            )


def label_intermediate_difficulty(success_rates: np.ndarray, r_min: float = 0.1, r_max: float = 0.9) -> np.ndarray:
    """GOID labels: True where R_min <= success rate <= R_max (Held et al.'s goals of intermediate difficulty)."""
    if not 0.0 <= r_min <= r_max <= 1.0:
        raise ValueError(f"need 0 <= r_min <= r_max <= 1, got r_min {r_min} and r_max {r_max}")
    rates = np.asarray(success_rates, dtype=np.float64)
    if rates.size and not (np.all(rates >= 0.0) and np.all(rates <= 1.0)):
        raise ValueError(f"success rates must be in [0, 1], got values in [{rates.min()}, {rates.max()}]")
    return (rates >= r_min) & (rates <= r_max)


class GoalGAN:
    """An LSGAN goal generator G(z) and a goal discriminator D(g) trained on GOID-labelled goals."""

    def __init__(
        self,
        goal_dim: int,
        config: GoalGANConfig,
        *,
        generator: torch.Generator,
        centre: np.ndarray | None = None,
        scale: np.ndarray | None = None,
        device: torch.device | str = "cpu",
    ) -> None:
        if goal_dim < 1:
            raise ValueError(f"goal_dim must be a positive integer, got {goal_dim}")
        self.goal_dim, self.config = int(goal_dim), config
        self.device = torch.device(device)
        self.torch_generator = generator
        self.generator_net = mlp([config.noise_dim, *config.generator_sizes, goal_dim])
        self.discriminator_net = mlp([goal_dim, *config.discriminator_sizes, 1])
        materialise(self.generator_net, generator, self.device)
        materialise(self.discriminator_net, generator, self.device)
        self.generator_optimizer = torch.optim.Adam(
            self.generator_net.parameters(), lr=config.lr, betas=(config.beta1, 0.999)
        )
        self.discriminator_optimizer = torch.optim.Adam(
            self.discriminator_net.parameters(), lr=config.lr, betas=(config.beta1, 0.999)
        )
        self.centre = torch.zeros(goal_dim, device=self.device)
        self.scale = torch.ones(goal_dim, device=self.device)
        self.set_goal_box(
            np.zeros(goal_dim) if centre is None else centre, np.ones(goal_dim) if scale is None else scale
        )
        self.train_iterations = 0  # iterations of ``train`` so far

    def set_goal_box(self, centre: np.ndarray, scale: np.ndarray) -> None:
        """Generated goals lie in centre ± scale (per dimension); D sees goals in these units."""
        centre, scale = np.asarray(centre, np.float64), np.asarray(scale, np.float64)
        if centre.shape != (self.goal_dim,) or scale.shape != (self.goal_dim,):
            raise ValueError(
                f"centre and scale must have shape ({self.goal_dim},), got {centre.shape} and {scale.shape}"
            )
        if not (np.all(np.isfinite(centre)) and np.all(np.isfinite(scale)) and np.all(scale > 0)):
            raise ValueError(f"the goal box needs a finite centre and a finite positive scale, got {centre}, {scale}")
        self.centre = torch.as_tensor(centre, dtype=torch.float32, device=self.device)
        self.scale = torch.as_tensor(scale, dtype=torch.float32, device=self.device)

    def _generate(self, noise: torch.Tensor) -> torch.Tensor:
        return self.centre + self.scale * torch.tanh(self.generator_net(noise))

    def _discriminate(self, goals: torch.Tensor) -> torch.Tensor:
        return self.discriminator_net((goals - self.centre) / self.scale).squeeze(-1)

    def _noise(self, shape: tuple[int, int], rng: np.random.Generator | None = None) -> torch.Tensor:
        """N(0, I) of ``shape`` from ``rng`` when given, else from the GAN's own generator."""
        if rng is None:
            return standard_normal(shape, self.torch_generator, self.device)
        return torch.as_tensor(rng.standard_normal(shape), dtype=torch.float32, device=self.device)

    @torch.no_grad()
    def sample(self, n: int, rng: np.random.Generator | None = None, noise: float = 0.0) -> np.ndarray:
        """``n`` generated goals (n, goal_dim) float32, plus Gaussian noise of std ``noise`` · scale when ``noise`` > 0
        (the authors' perturbed proposals); every draw from ``rng`` when given, else from the GAN's generator."""
        if noise < 0:
            raise ValueError(f"noise must be >= 0, got {noise}")
        goals = self._generate(self._noise((n, self.config.noise_dim), rng))
        if noise > 0:
            goals = goals + noise * self.scale * self._noise((n, self.goal_dim), rng)
        return goals.cpu().numpy().astype(np.float32)

    @torch.no_grad()
    def score(self, goals: np.ndarray) -> np.ndarray:
        """D(g) of goals (n, goal_dim): near b for goals like the good ones, near a for bad or generated ones."""
        return (
            self._discriminate(torch.as_tensor(np.asarray(goals), dtype=torch.float32, device=self.device))
            .cpu()
            .numpy()
        )

    def train(self, goals: np.ndarray, labels: np.ndarray, iterations: int) -> dict[str, float]:
        """``iterations`` LSGAN steps on labelled goals (n, goal_dim) with boolean GOID ``labels`` (n,): each a
        discriminator step on a minibatch drawn with replacement plus as many generated goals, then a generator
        step. Returns the mean losses of the last quarter of the iterations."""
        goals_array, labels_array = np.asarray(goals), np.asarray(labels)
        if goals_array.ndim != 2 or goals_array.shape[1] != self.goal_dim or len(goals_array) == 0:
            raise ValueError(f"goals must be a non-empty array (n, {self.goal_dim}), got shape {goals_array.shape}")
        if labels_array.shape != (len(goals_array),):
            raise ValueError(f"labels must have shape ({len(goals_array)},), got {labels_array.shape}")
        if iterations < 1:
            raise ValueError(f"iterations must be a positive integer, got {iterations}")
        config = self.config
        goal_tensor = torch.as_tensor(goals_array, dtype=torch.float32, device=self.device)
        label_tensor = torch.as_tensor(labels_array.astype(bool), device=self.device).float()
        discriminator_losses, generator_losses = [], []
        for _ in range(iterations):
            rows = torch.randint(len(goals_array), (config.batch_size,), generator=self.torch_generator)
            rows = rows.to(self.device)
            good = label_tensor[rows]
            targets = good * config.good_target + (1.0 - good) * config.bad_target
            with torch.no_grad():
                generated = self._generate(self._noise((config.batch_size, config.noise_dim)))
            discriminator_loss = ((self._discriminate(goal_tensor[rows]) - targets) ** 2).mean() + (
                (self._discriminate(generated) - config.bad_target) ** 2
            ).mean()
            self.discriminator_optimizer.zero_grad(set_to_none=True)
            discriminator_loss.backward()
            self.discriminator_optimizer.step()

            scores = self._discriminate(self._generate(self._noise((config.batch_size, config.noise_dim))))
            generator_loss = ((scores - config.generator_target) ** 2).mean()
            self.generator_optimizer.zero_grad(set_to_none=True)
            generator_loss.backward()
            self.generator_optimizer.step()  # D's gradients from this loss are cleared by its next zero_grad
            discriminator_losses.append(float(discriminator_loss.detach()))
            generator_losses.append(float(generator_loss.detach()))
        self.train_iterations += iterations
        tail = max(1, iterations // 4)
        return {
            "gan_discriminator_loss": float(np.mean(discriminator_losses[-tail:])),
            "gan_generator_loss": float(np.mean(generator_losses[-tail:])),
        }

    def _parts(self) -> dict[str, Any]:
        return {
            "generator_net": self.generator_net,
            "discriminator_net": self.discriminator_net,
            "generator_optimizer": self.generator_optimizer,
            "discriminator_optimizer": self.discriminator_optimizer,
            "torch_generator": self.torch_generator,
        }

    def state_dict(self) -> dict[str, Any]:
        return {
            **snapshot(self._parts()),
            "centre": self.centre.cpu().numpy().copy(),
            "scale": self.scale.cpu().numpy().copy(),
            "train_iterations": self.train_iterations,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        restore(type(self).__name__, self._parts(), {key: state[key] for key in self._parts()})
        self.set_goal_box(state["centre"], state["scale"])
        self.train_iterations = int(state["train_iterations"])


class GoalReplay:
    """The paper's buffer of old goals: a first-in-first-out store of at most ``capacity`` goals, where a goal is
    kept only if it is farther than ``min_distance`` (given per ``add``) from every goal already stored, so the
    buffer spreads over the goals seen rather than piling up copies of one region."""

    def __init__(self, capacity: int, goal_dim: int) -> None:
        if capacity < 1 or goal_dim < 1:
            raise ValueError(f"capacity and goal_dim must be positive integers, got {capacity} and {goal_dim}")
        self.capacity, self.goal_dim = int(capacity), int(goal_dim)
        self._goals = np.zeros((self.capacity, self.goal_dim), dtype=np.float32)
        self.added = 0  # goals stored so far, overwritten ones included; the next slot is added % capacity

    def __len__(self) -> int:
        return min(self.added, self.capacity)

    @property
    def goals(self) -> np.ndarray:
        """The stored goals (len, goal_dim) in slot order, a copy."""
        return self._goals[: len(self)].copy()

    def add(self, goals: np.ndarray, min_distance: float = 0.0) -> np.ndarray:
        """Store goals (n, goal_dim) one at a time (each checked against the ones stored before it) and return each
        goal's slot, −1 where it was within ``min_distance`` of a stored goal and not kept. Callers that attach data
        to goals (images, labels) keep it in arrays indexed by slot."""
        goals = np.asarray(goals, dtype=np.float32)
        if goals.ndim != 2 or goals.shape[1] != self.goal_dim:
            raise ValueError(f"goals must have shape (n, {self.goal_dim}), got {goals.shape}")
        if min_distance < 0:
            raise ValueError(f"min_distance must be >= 0, got {min_distance}")
        slots = np.full(len(goals), -1, dtype=np.int64)
        for index, goal in enumerate(goals):
            stored = self._goals[: len(self)]
            if len(stored) and min_distance > 0 and np.min(np.linalg.norm(stored - goal, axis=1)) <= min_distance:
                continue
            slot = self.added % self.capacity
            self._goals[slot] = goal
            self.added += 1
            slots[index] = slot
        return slots

    def replace_goals(self, goals: np.ndarray) -> None:
        """Overwrite every stored goal (slot order), e.g. with the same goals expressed in a new representation."""
        goals = np.asarray(goals, dtype=np.float32)
        if goals.shape != (len(self), self.goal_dim):
            raise ValueError(f"replacement goals must have shape ({len(self)}, {self.goal_dim}), got {goals.shape}")
        self._goals[: len(self)] = goals

    def sample_slots(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` slots drawn uniformly with replacement."""
        if not len(self):
            raise ValueError("cannot sample from an empty goal replay: add goals first")
        return rng.integers(len(self), size=n)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` stored goals (n, goal_dim) drawn uniformly with replacement."""
        return self._goals[self.sample_slots(n, rng)].copy()

    def state_dict(self) -> dict[str, Any]:
        return {"goals": self._goals[: len(self)].copy(), "added": self.added}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        goals = np.asarray(state["goals"], dtype=np.float32)
        added = int(state["added"])
        if goals.shape != (min(added, self.capacity), self.goal_dim):
            raise ValueError(
                f"goal replay state holds goals of shape {goals.shape}, expected "
                f"{(min(added, self.capacity), self.goal_dim)}"
            )
        self._goals[:] = 0
        self._goals[: len(goals)] = goals
        self.added = added
