# MuJoCo's Python bindings are compiled modules without type stubs, so a type checker sees none of MjModel, MjData,
# mj_step, ... . This stub declares the part of the bindings the suite uses (pyright reads it from typings/, its
# default stubPath); everything else of the package (Renderer, the GL contexts) comes from MuJoCo's own Python files.
# The models' and data's array fields (qpos, geom_rgba, mesh_vert, ...) are numpy arrays; only the scalars and
# accessors the suite calls are named.
from enum import IntEnum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mujoco.renderer import Renderer as Renderer

class _NamedElement:
    """A model or data element looked up by name (``model.body("hand")``); its fields are arrays."""

    id: int
    name: str
    def __getattr__(self, field: str) -> NDArray[Any]: ...

class MjOption:
    disableflags: int
    def __getattr__(self, field: str) -> Any: ...

class MjModel:
    nq: int
    nv: int
    nu: int
    nbody: int
    nmesh: int
    opt: MjOption
    vis: Any  # visual settings (quality, headlight, ...)
    @staticmethod
    def from_xml_string(xml: str, assets: dict[str, bytes] | None = None) -> MjModel: ...
    def body(self, name: str | int) -> _NamedElement: ...
    def joint(self, name: str | int) -> _NamedElement: ...
    def site(self, name: str | int) -> _NamedElement: ...
    def __getattr__(self, field: str) -> NDArray[Any]: ...

class MjData:
    time: float
    def __init__(self, model: MjModel) -> None: ...
    def __copy__(self) -> MjData: ...
    def site(self, name: str | int) -> _NamedElement: ...
    def __getattr__(self, field: str) -> NDArray[Any]: ...

class MjvCamera:
    type: int
    lookat: NDArray[np.float64]
    distance: float
    elevation: float
    azimuth: float
    def __init__(self) -> None: ...

class MjvOption:
    flags: NDArray[np.uint8]
    sitegroup: NDArray[np.uint8]
    def __init__(self) -> None: ...

class MjsBody:
    def add_body(self, **attributes: Any) -> MjsBody: ...
    def add_geom(self, **attributes: Any) -> Any: ...

class MjSpec:
    @staticmethod
    def from_string(xml: str) -> MjSpec: ...
    def body(self, name: str) -> MjsBody: ...
    def compile(self) -> MjModel: ...

class mjtCamera(IntEnum):
    mjCAMERA_FREE = 0

class mjtRndFlag(IntEnum):
    mjRND_SHADOW = 0
    mjRND_REFLECTION = 2
    mjRND_SKYBOX = 4

class mjtGeom(IntEnum):
    mjGEOM_BOX = 6

class mjtJoint(IntEnum):
    mjJNT_HINGE = 3

class mjtDisableBit(IntEnum):
    mjDSBL_CONTACT = 16

def mj_step(m: MjModel, d: MjData, nstep: int = 1) -> None: ...
def mj_forward(m: MjModel, d: MjData) -> None: ...
def mj_resetData(m: MjModel, d: MjData) -> None: ...
