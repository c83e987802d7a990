"""Scenes: the only way runs are described (docs/design.md, "Scenes").

Importing this package registers every scene module that exists in :data:`SCENES`.
"""

from __future__ import annotations

import importlib
import importlib.util

from ekflow.scenes.dataset import scene_dataset
from ekflow.scenes.parameters import Parameter, ParameterError
from ekflow.scenes.scene import (
    SCENES,
    SHARED_PARAMETER_NAMES,
    Scene,
    SceneResult,
    register_scene,
    run_scene,
    shared_parameters,
)

# The scenes of docs/design.md, imported when their module exists. Only a missing module is
# skipped: an ImportError raised inside an existing one is a bug and must surface.
SCENE_MODULES = (
    "taylor_green",
    "poiseuille",
    "lid_driven_cavity",
    "cylinder_lattice",
    "gouy_chapman",
    "eof_channel",
    "ek_corners",
    "li_air_pore",
    "sphere_lattice",
    "porous_image",
    "random_electrode",
    "slit_dispersion",
    "li_air_discharge",
)
for _module in SCENE_MODULES:
    if importlib.util.find_spec(f"{__name__}.{_module}") is not None:
        importlib.import_module(f"{__name__}.{_module}")

__all__ = [
    "SCENES",
    "SCENE_MODULES",
    "SHARED_PARAMETER_NAMES",
    "Parameter",
    "ParameterError",
    "Scene",
    "SceneResult",
    "register_scene",
    "run_scene",
    "scene_dataset",
    "shared_parameters",
]
