"""DSAE: deep spatial autoencoders (Finn et al. 2016) made goal-conditioned, the thesis's Fig 3.3 baseline.

Finn et al. learn feature points with a spatial autoencoder and reach a single goal image with guided policy
search. As the thesis does, the comparison keeps the representation and gives it the same off-policy learner and
goal conditioning as the others ("we allow the method to generalize to a variety of test goal images by using a
goal-conditioned Q-function"): TD3 on the feature points of the observation and of the goal image, reward
−‖f(s′) − f(g)‖ in feature-point space, real goal images for rollouts and HER future relabelling (80%), exactly
L&R's loop (``baselines/lange_riedmiller.py``) with ``SpatialAutoencoder`` in place of the autoencoder.

``latent_dim`` is twice the number of feature points (x and y of each): 16 points by default, the paper's 32
coordinates. The autoencoder reconstructs a grayscale image at a quarter of the side, as in the paper (60 px
there from 240 px).
"""

from __future__ import annotations

from dataclasses import dataclass

from ..benchmark.interfaces import MethodVariant
from .core.vae import SpatialAutoencoder
from .lange_riedmiller import LangeRiedmillerConfig
from .rig import RIG


@dataclass
class DSAEConfig(LangeRiedmillerConfig):
    latent_dim: int = 32  # 16 feature points (Finn et al.'s 32 coordinates)


# L&R's loop (RIG pursuing the task's goal images) with the spatial autoencoder.
DSAE = MethodVariant(
    RIG, "dsae", DSAEConfig, __name__, parts={"representation": SpatialAutoencoder, "imagines_goals": False}
)
