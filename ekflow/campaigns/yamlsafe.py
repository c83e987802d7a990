"""Reading a campaign file: plain YAML data only, and the line of every value.

PyYAML's composer gives the node tree with each node's position; the values are built here
from those nodes, not by a YAML constructor, so that no tag can build a Python object
(``!!python/object``, ``!!python/name``, ...) whatever loader PyYAML would have used, and so
that duplicate keys (which ``yaml.safe_load`` silently lets the last one win) are refused.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ekflow.campaigns.errors import CampaignError

# The only tags a campaign may use: plain mappings, lists and scalars.
_SCALAR_TAGS = {
    "tag:yaml.org,2002:str",
    "tag:yaml.org,2002:int",
    "tag:yaml.org,2002:float",
    "tag:yaml.org,2002:bool",
    "tag:yaml.org,2002:null",
}
# A date such as 2024-01-01 is text to a campaign, not a datetime.
_TEXT_TAGS = {"tag:yaml.org,2002:timestamp"}
_MAP_TAG = "tag:yaml.org,2002:map"
_SEQ_TAG = "tag:yaml.org,2002:seq"

FieldPath = tuple[str | int, ...]


def field_name(path: FieldPath) -> str:
    """``("sweep", "grid", "Re", 1)`` as ``sweep.grid.Re[1]``."""
    text = ""
    for part in path:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text or "(top level)"


@dataclass
class Document:
    """A campaign file's data and where each value is in the file.

    Parameters
    ----------
    data
        Plain Python data: dicts with text keys, lists, str, int, float, bool, None.
    source
        The file's name, as the user gave it, for messages.
    lines
        The 1-based line of each field path (``("sweep", "grid", "Re")``, ``(..., 0)``).
    text
        The file's text, copied into the output folder as it was.
    """

    data: Any
    source: str
    lines: dict[FieldPath, int] = field(default_factory=dict)
    text: str = ""

    def error(self, path: FieldPath, message: str) -> CampaignError:
        """A one-line error ``FILE:LINE: FIELD: message``, at the nearest known line."""
        line = None
        for depth in range(len(path), -1, -1):
            line = self.lines.get(tuple(path[:depth]))
            if line is not None:
                break
        where = f"{self.source}:{line}" if line is not None else self.source
        return CampaignError(f"{where}: {field_name(path)}: {' '.join(str(message).split())}")


def load_document(path: Path | str) -> Document:
    """Read and parse a campaign file into a :class:`Document`.

    Raises
    ------
    CampaignError
        The file cannot be read, is not YAML, uses a tag or a construct that is not plain
        data, or repeats a key (one line, with the file's line number).
    """
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        reason = error.strerror if isinstance(error, OSError) and error.strerror else str(error)
        raise CampaignError(f"{source}: cannot read the campaign file: {reason}") from None
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as error:
        mark = error.problem_mark or error.context_mark
        where = f"{source}:{mark.line + 1}" if mark is not None else source
        problem = error.problem or error.context or "not valid YAML"
        raise CampaignError(f"{where}: not valid YAML: {' '.join(problem.split())}") from None
    except yaml.YAMLError as error:
        raise CampaignError(f"{source}: not valid YAML: {' '.join(str(error).split())}") from None
    document = Document(data=None, source=source, text=text)
    if node is None:
        raise CampaignError(f"{source}: the campaign file is empty; it needs name, scene and sweep")
    document.data = _build(node, (), document, yaml.SafeLoader(""))
    return document


def _build(node: yaml.Node, path: FieldPath, document: Document, constructor: yaml.SafeLoader) -> Any:
    document.lines.setdefault(path, node.start_mark.line + 1)
    if isinstance(node, yaml.MappingNode):
        if node.tag != _MAP_TAG:
            raise document.error(path, f"YAML tag {node.tag!r} is not allowed; use plain mappings, lists and values")
        result: dict[str, Any] = {}
        for key_node, value_node in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                raise document.error(path, "YAML merge keys (<<) are not allowed; write the fields out")
            if not isinstance(key_node, yaml.ScalarNode) or key_node.tag != "tag:yaml.org,2002:str":
                raise document.error(path, f"key {key_node.value!r} is not text; keys must be plain names")
            key = key_node.value
            if key in result:
                document.lines[path + (key,)] = key_node.start_mark.line + 1
                raise document.error(path + (key,), "given twice; give each key once")
            document.lines[path + (key,)] = key_node.start_mark.line + 1
            result[key] = _build(value_node, path + (key,), document, constructor)
        return result
    if isinstance(node, yaml.SequenceNode):
        if node.tag != _SEQ_TAG:
            raise document.error(path, f"YAML tag {node.tag!r} is not allowed; use plain mappings, lists and values")
        return [_build(item, path + (index,), document, constructor) for index, item in enumerate(node.value)]
    if node.tag in _TEXT_TAGS:
        return node.value
    if node.tag not in _SCALAR_TAGS:
        raise document.error(path, f"YAML tag {node.tag!r} is not allowed; use plain mappings, lists and values")
    try:
        return constructor.construct_object(node)
    except yaml.YAMLError as error:
        raise document.error(path, f"not a valid value: {error}") from None
