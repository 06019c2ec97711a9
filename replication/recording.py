"""rerun-sdk recordings (``.rrd``) of each evaluation: rollouts, goals, the evaluator's paths (XY per task and
episode, as line strips) and what the method proposed.

One file per evaluation (``recordings/<run_id>/eval-<step>.rrd``), so a resumed run rewrites only the
evaluations it repeats. Open with ``rerun recordings/<run_id>/eval-000010.rrd``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr

from ..benchmark.protocol import EvaluationResult


def _log_array(stream: rr.RecordingStream, path: str, array: np.ndarray) -> None:
    array = np.asarray(array)
    if array.ndim == 2 and array.shape[1] == 2:
        stream.log(path, rr.Points2D(array, radii=0.05))
    elif array.ndim == 2 and array.shape[1] == 3:
        stream.log(path, rr.Points3D(array, radii=0.02))
    elif array.ndim == 0 or array.size == 1:
        stream.log(path, rr.Scalars(float(array.reshape(-1)[0])))
    elif array.ndim == 4 and array.shape[-1] == 3 and array.dtype == np.uint8:  # a sequence of RGB images
        for index, image in enumerate(array):  # (an episode's camera frames, a VAE's reconstructions)
            stream.log(f"{path}/{index}", rr.Image(image))
    else:
        stream.log(path, rr.Tensor(array))


def write_evaluation_recording(
    path: Path, *, run_id: str, step: int, result: EvaluationResult, method_arrays: dict[str, np.ndarray]
) -> None:
    stream = rr.RecordingStream("goalbench", recording_id=f"{run_id}-{step}")
    stream.save(str(path))
    stream.set_time("step", sequence=step)
    for name, value in result.metrics.items():
        stream.log(f"metrics/{name}", rr.Scalars(float(value)))
    for index, rollout in enumerate(result.rollouts):
        for name, array in rollout.items():
            array = np.asarray(array)
            if name == "achieved_goal" and array.ndim == 2 and array.shape[1] in (2, 3):
                strips = rr.LineStrips2D([array]) if array.shape[1] == 2 else rr.LineStrips3D([array])
                stream.log(f"rollouts/{index}/trajectory", strips)
            elif array.ndim == 1 and array.shape[0] in (2, 3):
                _log_array(stream, f"rollouts/{index}/{name}", array[None])
            else:
                _log_array(stream, f"rollouts/{index}/{name}", array)
    for name, array in result.artifacts.items():
        array = np.asarray(array)
        if array.ndim >= 3 and array.shape[-1] == 2 and array.dtype.kind == "f":  # paths: the meta-evaluator's XY
            stream.log(f"artifacts/{name}", rr.LineStrips2D(list(array.reshape(-1, *array.shape[-2:]))))
    for name, array in method_arrays.items():
        _log_array(stream, f"method/{name}", array)
    stream.flush()
