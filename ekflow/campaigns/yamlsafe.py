"""Reading a campaign file: plain YAML data only, and the line of every value.

PyYAML's composer gives the node tree with each node's position; the values are built here
from those nodes, not by a YAML constructor, so that no tag can build a Python object
(``!!python/object``, ``!!python/name``, ...) whatever loader PyYAML would have used, and so
that duplicate keys (which ``yaml.safe_load`` silently lets the last one win) are refused.

Parsing is bounded, so that no file of any content can take the machine's memory or time:
at most :data:`MAX_FILE_BYTES` of text, :data:`MAX_DEPTH` levels of nesting (checked on the
event stream, before any tree is built) and :data:`MAX_VALUES` values built, aliases counted
each time they are used (nine levels of nested aliases in 1 KB of text would otherwise
expand to billions of values).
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

# A campaign file is a few hundred lines; these bounds are far above any real one.
MAX_FILE_BYTES = 1 << 20
MAX_DEPTH = 32
MAX_VALUES = 100_000
# libyaml's parser when PyYAML has it (the same grammar, ten times faster).
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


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
    text = _read_text(Path(path), source)
    try:
        _check_depth(text, source)
        node = yaml.compose(text, Loader=_LOADER)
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
    document.data = _build(node, (), document, yaml.SafeLoader(""), [0])
    return document


def _read_text(path: Path, source: str) -> str:
    """The file's text, refused beyond :data:`MAX_FILE_BYTES` (``/dev/zero`` never ends)."""
    try:
        with open(path, "rb") as stream:
            data = stream.read(MAX_FILE_BYTES + 1)
    except OSError as error:
        raise CampaignError(f"{source}: cannot read the campaign file: {error.strerror or error}") from None
    if len(data) > MAX_FILE_BYTES:
        raise CampaignError(
            f"{source}: the campaign file is larger than {MAX_FILE_BYTES >> 20} MiB; allowed: at most "
            f"{MAX_FILE_BYTES} bytes (a sweep of that many values is not a campaign file's job)"
        )
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise CampaignError(f"{source}: cannot read the campaign file: not UTF-8 text ({error.reason})") from None


def _check_depth(text: str, source: str) -> None:
    """Refuse nesting deeper than :data:`MAX_DEPTH` from the event stream, which is flat.

    PyYAML's composer recurses once per level and would end in a ``RecursionError``.
    """
    depth = 0
    for event in yaml.parse(text, Loader=_LOADER):
        if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
            depth += 1
            if depth > MAX_DEPTH:
                line = event.start_mark.line + 1 if event.start_mark is not None else "?"
                raise CampaignError(
                    f"{source}:{line}: nested more than {MAX_DEPTH} levels deep; allowed: at most {MAX_DEPTH} levels"
                )
        elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
            depth -= 1


def _build(node: yaml.Node, path: FieldPath, document: Document, constructor: yaml.SafeLoader, built: list[int]) -> Any:
    # Each use of an alias builds its node again: count them all, or a few lines explode.
    built[0] += 1
    if built[0] > MAX_VALUES:
        raise document.error(
            path, f"more than {MAX_VALUES} values (counting each use of a YAML alias); allowed: at most {MAX_VALUES}"
        )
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
            result[key] = _build(value_node, path + (key,), document, constructor, built)
        return result
    if isinstance(node, yaml.SequenceNode):
        if node.tag != _SEQ_TAG:
            raise document.error(path, f"YAML tag {node.tag!r} is not allowed; use plain mappings, lists and values")
        return [_build(item, path + (index,), document, constructor, built) for index, item in enumerate(node.value)]
    if node.tag in _TEXT_TAGS:
        return node.value
    if node.tag not in _SCALAR_TAGS:
        raise document.error(path, f"YAML tag {node.tag!r} is not allowed; use plain mappings, lists and values")
    try:
        return constructor.construct_object(node)
    except yaml.YAMLError as error:
        raise document.error(path, f"not a valid value: {error}") from None
