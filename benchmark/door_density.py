"""Density evaluator of the VAE-only Visual Door study (thesis Table C.2): the NLL of held-out uniform door images.

Table C.2 reports the negative log-likelihood of "a uniform dataset" of Visual Door images under VAEs trained on a
uniform and on an unbalanced set (``baselines/skewfit_vae_study.py``). This protocol's images are the door's
presampled *test* goal states (``envs/goal_sets.py``, ``sawyer_door_test``: angles spread over [0, 0.83] rad, hands
over the box; disjoint from the training goal states an oracle trains on), the first ``NUM_IMAGES`` of them, each
rendered as its goal image (the scene reset to the state, the task's 48 px camera). The states are the protocol's
hashed cases; the images are rendered from them on first use (MuJoCo's renderer, not the cases, decides pixels).

The model is asked through ``Method.density_model()`` (a copy of the method's VAE, a ``GaussianLatentModel``);
log q̂(x) is the benchmark's own importance-sampled marginal (``benchmark/density.py``, estimator version 1 for
protocol version 1: ``ESTIMATORS``) with the protocol's own ``NUM_LATENTS`` = 100 posterior samples per image (ten times the method's N = 10 for skew weights, App. C.2.3.1:
the estimate's bias, which is a lower bound in expectation, shrinks with N) drawn from a torch generator seeded
by the protocol's seed at every evaluation, so the score depends on the model only and no method can bend it.

Metrics, in nats per image on images scaled to [0, 1] (a continuous density: the thesis's units are [NS], so only
values from this protocol are comparable; Table C.2's own numbers are not on this scale):

* ``nll``: −mean log q̂ over the images (Table C.2's number);
* ``nll_angle_bin_<k>`` (k = 1..4): the same over the images whose door angle lies in the k-th quarter of
  [0, 0.83] (bin 1 includes the few slightly negative angles of a door pushed shut), to show where a model fails.

Artifacts: ``per_image_nll`` and ``door_angles`` (one entry per image).

Task ids: ``goalbench/VisualDoorDensity-v1`` and ``-smoke-v1`` are Visual Door's image env under ids of their own
(``envs/__init__.py``), so that the registry keys this protocol by them and the method, which the harness builds
with the task id, renders its training images through the same env; the smoke variant uses 20 images.
"""

from __future__ import annotations

from typing import Any, cast

import gymnasium as gym
import numpy as np
import torch

from .. import envs  # noqa: F401  (registers the task ids)
from ..envs.goal_sets import GOAL_SETS, load_goal_set
from ..envs.image_goal import ImageGoalEnv
from ..envs.sawyer_door import MAX_GOAL_ANGLE
from .density import GaussianLatentModel, ImportanceSampledDensity
from .interfaces import CapabilityMissing, Method
from .protocol import EvaluationProtocol, EvaluationResult

NUM_IMAGES = {"goalbench/VisualDoorDensity-v1": 100, "goalbench/VisualDoorDensity-smoke-v1": 20}
NUM_LATENTS = 100
ANGLE_BIN_EDGES = tuple(float(edge) for edge in np.linspace(0.0, MAX_GOAL_ANGLE, 5))
TEST_GOAL_SET = "sawyer_door_test"
_DENSITY_BATCH = 10  # images per density pass: 100 latents × 10 images decoded at once (memory only)
# The estimator of each protocol version: a new estimator version needs a new protocol version (and frozen hash).
ESTIMATORS = {1: ImportanceSampledDensity(num_latents=NUM_LATENTS, batch_size=_DENSITY_BATCH, version=1)}


def angle_bins(angles: np.ndarray) -> np.ndarray:
    """The bin (0-3) of each door angle among ``ANGLE_BIN_EDGES``; angles outside [0, 0.83] go to the end bins."""
    return np.clip(np.digitize(angles, ANGLE_BIN_EDGES[1:-1]), 0, len(ANGLE_BIN_EDGES) - 2)


class DoorDensityProtocol(EvaluationProtocol):
    """NLL of a method's density model on held-out uniform Visual Door images (module docstring)."""

    version = 1
    seed = 702  # fixed evaluator seed (named after Table C.2)
    capabilities = ("density_model",)

    def __init__(self, task_id: str) -> None:
        self.num_images = self.cases_for(task_id, NUM_IMAGES, "Visual Door density")
        self.task_id = task_id
        self.image_size = int(gym.spec(task_id).kwargs["size"])
        self.states = load_goal_set(TEST_GOAL_SET)[: self.num_images]
        self._images: np.ndarray | None = None  # rendered on first use

    def parameters(self) -> dict[str, Any]:
        spec = GOAL_SETS[TEST_GOAL_SET]
        return {
            "num_images": self.num_images,
            "num_latents": NUM_LATENTS,
            "angle_bin_edges": list(ANGLE_BIN_EDGES),
            "goal_set": f"{spec.name}-v{spec.version}",
            "image_size": self.image_size,
        }

    def cases(self) -> dict[str, np.ndarray]:
        return {"states": self.states, "density_seed": np.array([self.seed], dtype=np.int64)}

    def images(self) -> np.ndarray:
        """The evaluation images (num_images, size, size, 3) uint8, rendered once per protocol instance."""
        if self._images is None:
            task = cast(ImageGoalEnv, gym.make(self.task_id).unwrapped)
            try:
                self._images = np.stack([task.goal_image(state) for state in self.states])
            finally:
                task.close()
        return self._images

    def evaluate(self, method: Method) -> EvaluationResult:
        model: GaussianLatentModel | None = method.density_model()
        if model is None:
            raise CapabilityMissing(f"method {method.name!r} provides no density model for density evaluation")
        device = next(model.parameters()).device if isinstance(model, torch.nn.Module) else "cpu"
        log_densities = ESTIMATORS[self.version].log_densities(
            model, self.images(), torch.Generator().manual_seed(self.seed), device
        )
        nll = -log_densities
        angles = self.states[:, 3]
        bins = angle_bins(angles)
        metrics = {"nll": float(np.mean(nll))}
        for index in range(len(ANGLE_BIN_EDGES) - 1):
            metrics[f"nll_angle_bin_{index + 1}"] = float(np.mean(nll[bins == index]))
        return EvaluationResult(metrics=metrics, artifacts={"per_image_nll": nll, "door_angles": angles.copy()})
