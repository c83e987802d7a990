"""Command-line overrides of a campaign file, ``KEY=VALUE``, and run selections, ``KEY=VALUE``.

``ekflow run c.yaml t_end=2 zeta=-4,-2,0 Re=range(0.5,2,0.5) cluster.workers=1``:

- ``KEY=VALUE`` fixes a scene parameter for every run (it leaves the sweep if it was swept);
- ``KEY=A,B,C`` and ``KEY=range(START,STOP[,STEP])`` (STOP excluded, as Python's ``range``;
  numbers may be floats) sweep it on the grid instead, replacing what the file said;
- a top-level field or a dotted one (``retries=2``, ``run_timeout=60``, ``cluster.workers=1``,
  ``name=...``, ``output=...``) replaces that field.

Values are read as YAML scalars (``2`` an integer, ``0.5`` a number, ``implicit1`` text), so
they mean what they would mean in the file; the scene then types and checks them. The campaign
file kept in the output folder is the file as overridden, so ``ekflow status`` and ``ekflow
collect`` see the same runs.
"""

from __future__ import annotations

import copy
import math
import re
from typing import Any, Mapping, Sequence

import yaml

from ekflow.campaigns.errors import CampaignError
from ekflow.campaigns.yamlsafe import Document

_RANGE = re.compile(r"^range\((?P<arguments>[^()]*)\)$")
#: A range this long is a typo (range(0,1,1e-9)), not a sweep.
MAX_RANGE_VALUES = 10_000
FIELDS = ("name", "scene", "retries", "run_timeout", "output", "cluster")


def split_override(text: str, option: str = "override") -> tuple[str, str]:
    """``"zeta=-4"`` as ``("zeta", "-4")``; :class:`CampaignError` naming ``option`` otherwise."""
    key, equals, value = text.partition("=")
    key = key.strip()
    if not equals or not key or not value.strip():
        raise CampaignError(f"{option}: {text!r} is not KEY=VALUE; e.g. t_end=2, zeta=-4,-2 or Re=range(1,4)")
    return key, value.strip()


def override_values(text: str, key: str) -> list[Any] | None:
    """The values of a sweep override (``A,B,C`` or ``range(...)``), or ``None`` for one value."""
    found = _RANGE.match(text.replace(" ", ""))
    if found:
        return _range(found.group("arguments"), key, text)
    if "," in text:
        return [_scalar(item.strip()) for item in text.split(",") if item.strip()]
    return None


def apply_overrides(document: Document, overrides: Sequence[str]) -> Document:
    """A copy of ``document`` with ``overrides`` applied, its text the overridden file.

    Raises
    ------
    CampaignError
        An override that is not ``KEY=VALUE``, a bad range, or a field that cannot be set.
    """
    if not overrides:
        return document
    data = copy.deepcopy(document.data)
    if not isinstance(data, dict):
        raise CampaignError(f"{document.source}: a campaign file must be a mapping with name, scene and sweep")
    for text in overrides:
        key, value = split_override(text)
        if key.split(".")[0] in FIELDS:
            _set_field(data, key, _scalar(value), text)
            continue
        values = override_values(value, key)
        for section in ("grid", "zip"):
            swept = (data.get("sweep") or {}).get(section)
            if isinstance(swept, dict):
                swept.pop(key, None)
        fixed = data.get("parameters")
        if isinstance(fixed, dict):
            fixed.pop(key, None)
        if values is None:
            if not isinstance(data.get("parameters"), dict):
                data["parameters"] = {}
            data["parameters"][key] = _scalar(value)
        else:
            sweep = data.setdefault("sweep", {})
            if not isinstance(sweep, dict):
                raise CampaignError(f"override {text!r}: the file's sweep is not a mapping")
            if not isinstance(sweep.get("grid"), dict):
                sweep["grid"] = {}
            sweep["grid"][key] = values
    for section in ("grid", "zip"):  # a zip emptied by overrides is no zip
        sweep = data.get("sweep")
        if isinstance(sweep, dict) and sweep.get(section) == {}:
            sweep.pop(section)
    header = f"# {document.source} with overrides: {' '.join(overrides)}\n"
    text = header + yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
    return Document(data=data, source=document.source, lines=dict(document.lines), text=text)


def parse_selection(items: Sequence[str]) -> dict[str, str]:
    """``--only KEY=VALUE`` options as a mapping (each key once)."""
    selection: dict[str, str] = {}
    for item in items:
        key, value = split_override(item, "--only")
        if key in selection:
            raise CampaignError(f"--only: {key!r} is given twice; give each parameter once")
        selection[key] = value
    return selection


def matches(parameters: Mapping[str, Any], selection: Mapping[str, Any]) -> bool:
    """Whether a run's resolved ``parameters`` have every value of a typed ``selection``."""
    for key, wanted in selection.items():
        value = parameters.get(key)
        if isinstance(wanted, float) and isinstance(value, (int, float)) and not isinstance(value, bool):
            if not math.isclose(float(value), wanted, rel_tol=1e-12, abs_tol=1e-300):
                return False
        elif value != wanted:
            return False
    return True


def typed_selection(scene: Any, selection: Mapping[str, str], option: str = "--only") -> dict[str, Any]:
    """``selection``'s values typed by ``scene``'s parameters (unknown names and bad values refused)."""
    from ekflow.scenes import ParameterError

    typed = {}
    for key, value in selection.items():
        try:
            typed[key] = scene.parameter(key).validate(value)
        except ParameterError as error:
            raise CampaignError(f"{option}: {error}") from None
    return typed


def _set_field(data: dict[str, Any], key: str, value: Any, text: str) -> None:
    parts = key.split(".")
    target = data
    for part in parts[:-1]:
        if not isinstance(target.get(part), dict):
            target[part] = {}
        target = target[part]
    target[parts[-1]] = value


def _scalar(text: str) -> Any:
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    return value if isinstance(value, (str, int, float, bool)) or value is None else text


def _range(arguments: str, key: str, text: str) -> list[Any]:
    items = [item for item in arguments.split(",")]
    numbers: list[float] = []
    for item in items:
        try:
            numbers.append(float(item))
        except ValueError:
            raise CampaignError(f"override {key}={text}: {item!r} is not a number; allowed: range(START,STOP[,STEP])") from None
    if not 1 <= len(numbers) <= 3:
        raise CampaignError(f"override {key}={text}: give range(STOP), range(START,STOP) or range(START,STOP,STEP)")
    start, stop, step = (0.0, numbers[0], 1.0) if len(numbers) == 1 else (numbers[0], numbers[1], numbers[2] if len(numbers) == 3 else 1.0)
    if step == 0 or not all(math.isfinite(number) for number in (start, stop, step)):
        raise CampaignError(f"override {key}={text}: STEP must be a finite number other than 0")
    count = math.ceil((stop - start) / step - 1e-9)
    if count <= 0:
        raise CampaignError(f"override {key}={text}: the range is empty; allowed: START before STOP in the direction of STEP")
    if count > MAX_RANGE_VALUES:
        raise CampaignError(f"override {key}={text}: {count} values; allowed: at most {MAX_RANGE_VALUES}")
    integral = all(float(number).is_integer() for number in (start, step)) and all("." not in item and "e" not in item.lower() for item in items)
    values = [start + index * step for index in range(count)]
    return [int(value) for value in values] if integral else [float(f"{value:.12g}") for value in values]
