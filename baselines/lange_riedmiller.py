"""L&R: Lange & Riedmiller's deep autoencoder representation as a goal-reaching baseline (thesis Fig 3.3).

The RIG paper's "L&R" baseline learns a deterministic convolutional autoencoder on the same random-policy images
and does goal-conditioned TD3 on its codes, with the reward −‖z′ − z_g‖ in code space. What it lacks against RIG
is what Fig 3.3 tests: no latent density, so no imagined goals. As the thesis says of all prior methods, it is
given real goal images for its rollouts: each episode's goal is the task's goal image, encoded; relabelling is
HER's ``future`` only (k = 4: 80% of the goals), since there is no prior to relabel from.

Everything else (TD3 and its Table C.1 settings, OU noise, pretraining, fine-tuning and re-encoding on the
schedule, the evaluator's agent) is RIG's code (``baselines/rig.py``) with the autoencoder
(``ConvAutoencoder``: the same layers, no KL) in place of the β-VAE.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ..benchmark.interfaces import MethodVariant
from .core.replay import RelabelConfig
from .core.vae import ConvAutoencoder
from .rig import RIG, RIGConfig


@dataclass
class LangeRiedmillerConfig(RIGConfig):
    relabel: RelabelConfig = field(default_factory=lambda: RelabelConfig.her(4))  # HER future, k = 4 ([NS])
    beta: float = 0.0  # no KL term: a deterministic autoencoder

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.relabel.env:
            raise ValueError("L&R has no latent prior to relabel from: relabel.env must be 0")
        if self.reward != "latent_distance":
            raise ValueError(f"L&R's reward is the distance in code space (latent_distance), got {self.reward!r}")


# RIG with the autoencoder, pursuing the task's own goal image in each episode.
LangeRiedmiller = MethodVariant(
    RIG,
    "lange-riedmiller",
    LangeRiedmillerConfig,
    __name__,
    parts={"representation": ConvAutoencoder, "imagines_goals": False},
)
