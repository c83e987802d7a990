"""A campaign's runs: the grid's Cartesian product crossed with the zipped rows, and their keys.

A run's key is a content hash of what determines its result, so that the same run in two
campaigns, or in a rerun of one, has the same file, and a changed parameter never reuses an
old result: sha256 of canonical JSON of {scene, resolved parameters, solver version}, first
16 hex characters.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from typing import Any

from ekflow.campaigns.errors import CampaignError
from ekflow.campaigns.schema import Campaign

KEY_LENGTH = 16


@dataclass(frozen=True)
class Run:
    """One run of a campaign.

    Parameters
    ----------
    index
        Position in the expansion (grid in row-major order, then zipped rows).
    key
        :func:`run_key` of the scene and resolved parameters.
    scene
        The scene's name.
    parameters
        Every resolved parameter of the scene.
    swept
        The swept parameters' values only (grid and zip), in campaign order.
    grid_index, zip_index
        The run's position along each grid parameter, and its row of the zip (``None``
        without a zip): its place in ``campaign.nc``.
    """

    index: int
    key: str
    scene: str
    parameters: dict[str, Any]
    swept: dict[str, Any]
    grid_index: tuple[int, ...]
    zip_index: int | None

    def label(self) -> str:
        """``Re=0.02 scheme=implicit1``: the swept values, for tables and messages."""
        return " ".join(f"{name}={_short(value)}" for name, value in self.swept.items())


def run_key(scene: str, parameters: dict[str, Any], solver_version: str) -> str:
    """The content hash naming a run's file.

    Parameters
    ----------
    scene
        The scene's name.
    parameters
        Every resolved parameter (typed; ``None`` for derived ones).
    solver_version
        ``solver.__version__``: a new solver gives new results.

    Returns
    -------
    str
        The first :data:`KEY_LENGTH` hex characters of the sha256 of canonical JSON.
    """
    canonical = json.dumps(
        {"scene": scene, "parameters": parameters, "solver_version": solver_version},
        sort_keys=True,
        separators=(",", ":"),
        allow_nan=False,
        ensure_ascii=True,
    )
    return hashlib.sha256(canonical.encode("ascii")).hexdigest()[:KEY_LENGTH]


def expand_runs(campaign: Campaign) -> list[Run]:
    """Every run of ``campaign``, each resolved by its scene and keyed.

    Raises
    ------
    CampaignError
        A combination the scene refuses, or two runs that resolve to the same parameters.
    """
    import solver
    from ekflow.scenes import SCENES, ParameterError

    scene = SCENES[campaign.scene]
    grid_names = list(campaign.grid)
    zip_rows = len(next(iter(campaign.zip.values()))) if campaign.zip else None
    runs: list[Run] = []
    seen: dict[str, int] = {}
    grid_positions = itertools.product(*(range(len(campaign.grid[name])) for name in grid_names))
    for grid_index in grid_positions:
        for zip_index in range(zip_rows) if zip_rows is not None else (None,):
            swept = {name: campaign.grid[name][position] for name, position in zip(grid_names, grid_index)}
            if zip_index is not None:
                swept.update({name: values[zip_index] for name, values in campaign.zip.items()})
            index = len(runs)
            try:
                parameters = scene.resolve({**campaign.parameters, **swept})
            except ParameterError as error:
                raise CampaignError(f"{campaign.source}: sweep: run {index} ({_label(swept)}): {error}") from None
            key = run_key(scene.name, parameters, solver.__version__)
            if key in seen:
                raise CampaignError(
                    f"{campaign.source}: sweep: runs {seen[key]} and {index} ({_label(swept)}) are the same run; "
                    "give each combination once"
                )
            seen[key] = index
            runs.append(Run(index, key, scene.name, parameters, swept, tuple(grid_index), zip_index))
    return runs


def _label(swept: dict[str, Any]) -> str:
    return " ".join(f"{name}={_short(value)}" for name, value in swept.items())


def _short(value: Any) -> str:
    if isinstance(value, float) and math.isfinite(value):
        return f"{value:g}"
    return "none" if value is None else str(value).lower() if isinstance(value, bool) else str(value)
