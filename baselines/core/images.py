"""What RIG and Skew-Fit do with images before (and besides) RL: thesis Alg. 2, steps 1-3.

1. ``collect_random_images``: a dataset D of images from an exploration policy that ignores the goal. As the
   authors' dataset generator (rlkit's RIG launcher): Ornstein-Uhlenbeck random actions, the environment set
   to a freshly sampled goal state every ``reset_every`` steps so that objects are seen in many places (a
   random hand rarely moves a puck), every step's image kept. The thesis uses 100 images for Visual Reacher
   and 10,000 for the other tasks.
2. ``pretrain_vae``: the β-VAE fitted to D by Adam on minibatches.
3. ``fit_latent_prior``: the "fitted prior", a diagonal Gaussian on the encoder means of D, from which RIG
   samples exploration and relabelling goals instead of N(0, I).

``pretrain_selected_vae`` is the thesis's VAE-seed protocol for LEAP's image methods (Fig 4.6: "VAEs are trained
first, the top-N VAE seeds are kept by VAE loss, and one RL seed is run per kept VAE"; Fig 4.9: the top-1 with 5 RL
seeds; Fig 4.8: the top 5 with 3 RL seeds each): steps 1-2 from each of ``candidates`` VAE seeds, the same for every
RL seed, ranked by held-out loss; RL seed s takes the (s mod ``kept``)-th best. Each run retrains the candidates
(the ranking is deterministic, so every run of a config ranks them alike) rather than sharing them across runs.

Step 1's Ornstein-Uhlenbeck actions are ``core/exploration.py``'s process, RIG's exploration noise too (θ = 0.15,
σ = 0.3, Table C.1). Every draw comes from a generator the caller passes, so datasets and runs are seeded.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ... import envs  # noqa: F401  (registers the task ids)
from ...envs.image_goal import ImageGoalEnv
from .exploration import OrnsteinUhlenbeckNoise
from .vae import Representation, images_to_tensor


def collect_random_images(task_id: str, n: int, seed: int, *, reset_every: int = 100) -> np.ndarray:
    """``n`` images (n, H, W, 3) uint8 of an image task under OU random actions, the task set to a sampled goal
    state every ``reset_every`` steps (step 1 above)."""
    if n < 1 or reset_every < 1:
        raise ValueError(f"n and reset_every must be positive, got {n} and {reset_every}")
    env = gym.make(task_id)
    task = env.unwrapped
    if not isinstance(task, ImageGoalEnv):
        raise ValueError(f"{task_id} is not an image task (goalbench.envs.image_goal.ImageGoalEnv)")
    action_space = env.action_space
    assert isinstance(action_space, gym.spaces.Box), "the image tasks' actions are a box"
    rng = np.random.default_rng(seed)
    noise = OrnsteinUhlenbeckNoise(action_space.shape[0])
    low, high = action_space.low, action_space.high
    images = []
    try:
        while len(images) < n:
            state = task.state_task.sample_goals(1, rng)[0]  # a goal state to start from: objects moved
            observation, _ = env.reset(
                seed=int(rng.integers(2**31)), options={"start_state": task.state_task.view_start_for_goal(state)}
            )
            noise.reset()
            images.append(observation["observation"])
            for _ in range(min(reset_every, n) - 1):
                if len(images) >= n:
                    break
                observation, *_ = env.step(np.clip(noise.sample(rng), low, high).astype(np.float32))
                images.append(observation["observation"])
    finally:
        env.close()
    return np.stack(images[:n])


@dataclass(frozen=True)
class PretrainResult:
    losses: np.ndarray  # the β-ELBO loss of every minibatch, in order
    test_loss: float  # on the held-out fraction (NaN without one)


def pretrain_vae(
    vae: Representation,
    images: np.ndarray,
    *,
    beta: float,
    batches: int,
    batch_size: int = 128,
    lr: float = 1e-3,
    test_fraction: float = 0.1,
    anneal_batches: int = 0,
    generator: torch.Generator,
    device: torch.device | str = "cpu",
) -> PretrainResult:
    """Fit the β-VAE to ``images`` by Adam on uniformly drawn minibatches (step 2 above); the authors hold out
    10% of the dataset as a test set (``test_fraction``). ``images`` are uint8 (n, H, W, 3), or float state vectors
    (n, d) for an MLP VAE (LEAP's ant). ``anneal_batches`` > 0 raises the KL weight linearly from 0 to ``beta`` over
    that many minibatches (DisCo's VAE, App. E.1.2), then keeps it."""
    if batches < 1 or batch_size < 1 or not 0.0 <= test_fraction < 1.0 or anneal_batches < 0:
        raise ValueError(
            f"need batches >= 1, batch_size >= 1, test_fraction in [0, 1) and anneal_batches >= 0, got {batches}, "
            f"{batch_size}, {test_fraction}, {anneal_batches}"
        )
    if images.dtype == np.uint8:
        data = images_to_tensor(images, device)
    else:
        data = torch.as_tensor(np.asarray(images, dtype=np.float32), device=device)
    order = torch.randperm(len(data), generator=generator)
    held_out = int(round(test_fraction * len(data)))
    test, train = data[order[:held_out]], data[order[held_out:]]
    optimizer = torch.optim.Adam(vae.parameters(), lr=lr)
    losses = []
    for index in range(batches):
        batch = train[torch.randint(0, len(train), (batch_size,), generator=generator)]
        weight = beta * min(1.0, index / anneal_batches) if anneal_batches else beta
        loss = vae.loss(batch, weight, generator)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        losses.append(float(loss.detach()))
    with torch.no_grad():
        test_loss = float(vae.loss(test, beta, generator)) if held_out else float("nan")
    return PretrainResult(np.asarray(losses), test_loss)


VAE_SEED_BASE = 7_000  # candidate k's images and initial weights come from VAE seed VAE_SEED_BASE + k (any constant)


def check_vae_seed_protocol(candidates: Any, kept: Any) -> None:
    """Refuse counts the VAE-seed protocol cannot use (a config's ``vae_candidates`` and ``vae_kept``)."""
    for name, value in (("vae_candidates", candidates), ("vae_kept", kept)):
        if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    if kept > candidates:
        raise ValueError(
            f"vae_kept ({kept}) must be at most vae_candidates ({candidates}): the kept VAEs are the best candidates, "
            f"1 <= vae_kept <= vae_candidates"
        )


@dataclass(frozen=True)
class SelectedVAE:
    """The VAE a run keeps under the VAE-seed protocol, with what it was chosen from."""

    vae: Representation
    dataset: np.ndarray  # its pretraining images D
    result: PretrainResult
    vae_seed: int
    ranking: tuple[int, ...]  # the candidates' VAE seeds, lowest held-out loss first


def pretrain_selected_vae(
    build: Callable[[torch.Generator], Representation],
    task_id: str,
    rl_seed: int,
    *,
    candidates: int,
    kept: int,
    images: int,
    beta: float,
    batches: int,
    batch_size: int,
    lr: float,
    device: torch.device | str = "cpu",
    collect: Callable[[str, int, int], np.ndarray] = collect_random_images,
) -> SelectedVAE:
    """The VAE-seed protocol of the module docstring: ``build(generator)`` makes a fresh, untrained representation;
    ``collect(task_id, n, seed)`` its training data (images by default)."""
    check_vae_seed_protocol(candidates, kept)
    losses, best = [], []  # every candidate's (loss, seed); the ``kept`` best of them, trained
    for vae_seed in range(VAE_SEED_BASE, VAE_SEED_BASE + candidates):
        generator = torch.Generator().manual_seed(vae_seed)
        vae = build(generator).to(device)
        dataset = collect(task_id, images, vae_seed)
        result = pretrain_vae(
            vae, dataset, beta=beta, batches=batches, batch_size=batch_size, lr=lr, generator=generator, device=device
        )
        if not np.isfinite(result.test_loss):
            raise ValueError(f"the VAE-seed protocol ranks by held-out loss: {images} images hold out none")
        losses.append((result.test_loss, vae_seed))
        best = sorted([*best, (result.test_loss, vae_seed, vae, dataset, result)], key=lambda c: c[:2])[:kept]
    _, vae_seed, vae, dataset, result = best[rl_seed % kept]
    return SelectedVAE(vae, dataset, result, vae_seed, tuple(seed for _, seed in sorted(losses)))


@torch.no_grad()
def fit_latent_prior(
    vae: Representation, images: np.ndarray, device: torch.device | str = "cpu", batch_size: int = 512
) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation (per latent dimension) of the encoder means of ``images`` (step 3 above)."""
    means = torch.cat(
        [
            vae.encode(images_to_tensor(images[start : start + batch_size], device))[0]
            for start in range(0, len(images), batch_size)
        ]
    )
    return means.mean(dim=0).cpu().numpy(), means.std(dim=0).cpu().numpy()
