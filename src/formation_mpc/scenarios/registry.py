"""Named scenarios (the package's ``scenarios/data/*.yaml``) and loading from files or text.

A registered scenario is a YAML file shipped in the package; its file name (without
``.yaml``) is its name, as in ``load_scenario("paper-fig2")``. Anything else given to
:func:`load_scenario` is taken as the path of a YAML file.
"""

from __future__ import annotations

import difflib
import os
import re
from collections.abc import Mapping
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any

import yaml

from formation_mpc.core.errors import ScenarioError
from formation_mpc.core.textfile import FileTooLarge, read_text_limited
from formation_mpc.scenarios.document import Scenario, changed_document, validate_scenario

__all__ = [
    "MAX_FILE_BYTES",
    "MAX_YAML_NODES",
    "list_scenarios",
    "load_scenario",
    "load_scenario_file",
    "load_scenario_text",
    "registered_names",
    "scenario_from_dict",
    "strict_yaml",
]

#: Largest scenario or study file read (bytes): far beyond any real one, so that a path to
#: something endless (``/dev/zero``) is refused before it fills the memory.
MAX_FILE_BYTES = 10_000_000

_DATA_PACKAGE = "formation_mpc.scenarios"
_DATA_FOLDER = "data"
_SUFFIXES = (".yaml", ".yml")
#: Most values a scenario document may hold once its aliases are expanded (a scenario has
#: a few hundred; nested aliases can make a 1 kB file expand to billions).
MAX_YAML_NODES = 10_000


def _expanded_size(node: yaml.Node, sizes: dict[int, int], open_: set[int]) -> int:
    """Values ``node`` stands for with its aliases expanded (memoised per node, so linear)."""
    key = id(node)
    if key in sizes:
        return sizes[key]
    if key in open_:  # an alias inside its own anchor: endless
        return MAX_YAML_NODES + 1
    open_.add(key)
    total = 1
    if isinstance(node, yaml.SequenceNode):
        for child in node.value:
            total += _expanded_size(child, sizes, open_)
            if total > MAX_YAML_NODES:
                break
    elif isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            total += _expanded_size(k, sizes, open_) + _expanded_size(v, sizes, open_)
            if total > MAX_YAML_NODES:
                break
    open_.discard(key)
    sizes[key] = total
    return total


def _too_large(node: yaml.Node, sizes: dict[int, int], aliases: bool) -> str:
    """Why a document is refused as too large: how, and its largest top-level key."""
    how = (
        "expands to more than {n} values through its aliases (&name / *name)"
        if aliases
        else "holds more than {n} values"
    ).format(n=MAX_YAML_NODES)
    where = ""
    if isinstance(node, yaml.MappingNode):
        # The count stops where it passes the limit: name the key it got to (the keys after
        # it are not counted, so "largest" could not be told).
        total = 1
        for key, value in node.value:
            total += sizes.get(id(key), 0) + sizes.get(id(value), 0)
            if total > MAX_YAML_NODES:
                if isinstance(key, yaml.ScalarNode):
                    count = sizes.get(id(value), 0)
                    where = f" (the count passes it in key {key.value}, of {count} values)"
                break
    return f"the document {how}{where}; a scenario holds a few hundred"


#: YAML 1.1's implicit int and float forms as PyYAML resolves them, less base 60.
_NUMBER_FORMS = {
    "tag:yaml.org,2002:int": re.compile(
        r"""^(?:[-+]?0b[0-1_]+
            |[-+]?0[0-7_]+
            |[-+]?(?:0|[1-9][0-9_]*)
            |[-+]?0x[0-9a-fA-F_]+)$""",
        re.X,
    ),
    "tag:yaml.org,2002:float": re.compile(
        r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+][0-9]+)?
            |\.[0-9][0-9_]*(?:[eE][-+][0-9]+)?
            |[-+]?\.(?:inf|Inf|INF)
            |\.(?:nan|NaN|NAN))$""",
        re.X,
    ),
}


def _without_base_60(
    resolvers: dict[Any, list[tuple[str, re.Pattern[str]]]],
) -> dict[Any, list[tuple[str, re.Pattern[str]]]]:
    """YAML 1.1's implicit resolvers less its base-60 numbers (``1:30`` read as 90).

    A base-60 number is nearly always a slip (a time written as minutes, or a colon for a
    dot); read as text instead, the field's check refuses it as not a number.
    """
    return {
        first: [(tag, _NUMBER_FORMS.get(tag, pattern)) for tag, pattern in entries]
        for first, entries in resolvers.items()
    }


class _StrictLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a key given twice and aliases that expand too far.

    Base-60 numbers (``1:30``) are read as text (see :func:`_without_base_60`).
    """

    yaml_implicit_resolvers = _without_base_60(yaml.SafeLoader.yaml_implicit_resolvers)

    def compose_document(self) -> yaml.Node:
        """The document's node graph, refused if its aliases expand past the limit."""
        node: yaml.Node = super().compose_document()
        sizes: dict[int, int] = {}
        if node is not None and _expanded_size(node, sizes, set()) > MAX_YAML_NODES:
            raise yaml.composer.ComposerError(
                None, None, _too_large(node, sizes, self.anchors_seen), node.start_mark
            )
        return node

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node:
        """As PyYAML's, counting the anchors the document defines."""
        if self.check_event(yaml.AliasEvent):
            self.anchors_seen = True
        return super().compose_node(parent, index)

    anchors_seen = False

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        if not isinstance(node, yaml.MappingNode):
            return super().construct_mapping(node, deep=deep)  # raises ConstructorError
        seen: dict[Any, yaml.Mark] = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":
                continue  # '<<' merge keys may be overridden by the mapping's own keys
            key = self.construct_object(key_node, deep=deep)
            try:
                duplicate = key in seen
            except TypeError:
                continue  # unhashable key; the base class reports it
            if duplicate:
                first = seen[key]
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping",
                    node.start_mark,
                    f"found duplicate key {key!r} (first given on line {first.line + 1})",
                    key_node.start_mark,
                )
            seen[key] = key_node.start_mark
        return super().construct_mapping(node, deep=deep)


def _yaml_problem(exc: yaml.YAMLError) -> str:
    if isinstance(exc, yaml.reader.ReaderError):  # a character YAML does not allow
        char = exc.character if isinstance(exc.character, int) else ord(exc.character)
        return (
            f"invalid YAML: position {exc.position + 1}: unacceptable character "
            f"#x{char:04x} ({exc.reason})"
        )
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None) or str(exc)
    context = getattr(exc, "context", None)
    context_mark = getattr(exc, "context_mark", None)
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    text = f"{where}{problem}"
    if context:
        started = ""
        if context_mark is not None and (mark is None or context_mark.line != mark.line):
            started = f" started on line {context_mark.line + 1}"
        text += f" ({context}{started})"
    return "invalid YAML: " + " ".join(text.split())


def strict_yaml(text: str) -> Any:
    """Parse YAML as scenario files are: safe, no key given twice, aliases bounded.

    Raises:
        yaml.YAMLError: Not YAML, a duplicate key, or aliases that expand too far.
    """
    return yaml.load(text, Loader=_StrictLoader)  # a SafeLoader subclass


def scenario_from_dict(
    doc: Mapping[str, Any], source: str | None = None, *, base_dir: str | Path | None = None
) -> Scenario:
    """Validate a scenario given as a mapping (a parsed YAML document).

    Args:
        doc: The scenario document.
        source: Where it came from, for messages.
        base_dir: Folder that relative file names (``leader.file``) start from.

    Returns:
        The validated scenario.

    Raises:
        ScenarioError: Listing every problem found.
    """
    return validate_scenario(doc, source=source, base_dir=base_dir)


def load_scenario_text(
    text: str,
    source: str | None = None,
    *,
    base_dir: str | Path | None = None,
    changes: Mapping[str, Any] | None = None,
) -> Scenario:
    """Parse and validate scenario YAML text.

    Args:
        text: The YAML text.
        source: Where it came from, for messages.
        base_dir: Folder that relative file names (``leader.file``) start from.
        changes: Values set by dotted path in the parsed text before it is validated
            (:func:`~formation_mpc.scenarios.document.changed_document`).

    Returns:
        The validated scenario.

    Raises:
        ScenarioError: On a YAML syntax error, a duplicate key, a top level that is not a
            mapping, or any validation problem.
    """
    try:
        doc = strict_yaml(text)
    except yaml.YAMLError as exc:
        raise ScenarioError([("yaml", _yaml_problem(exc))], source) from None
    except RecursionError:
        raise ScenarioError([("yaml", "invalid YAML: nested too deeply")], source) from None
    except Exception as exc:
        # PyYAML lets some bad scalars through as plain Python errors: the timestamp
        # 2024-13-01 raises ValueError, "!!timestamp 5" AttributeError.
        raise ScenarioError([("yaml", f"invalid YAML value: {exc}")], source) from None
    if changes:
        doc = changed_document(doc, changes)
    return validate_scenario(doc, source=source, base_dir=base_dir)


def load_scenario_file(
    path: str | os.PathLike[str], changes: Mapping[str, Any] | None = None
) -> Scenario:
    """Load and validate a scenario YAML file; relative ``leader.file`` starts at its folder.

    ``changes`` are set by dotted path before the file is validated (see
    :func:`load_scenario_text`).

    Raises:
        ScenarioError: If the file cannot be read or is not a valid scenario.
    """
    file = Path(path).expanduser()
    try:
        text = read_text_limited(file, MAX_FILE_BYTES)
    except FileTooLarge:
        raise ScenarioError(
            [
                (
                    "scenario",
                    f"{file} holds more than {MAX_FILE_BYTES // 1_000_000} MB; a scenario "
                    "file holds a few kB",
                )
            ],
            str(file),
        ) from None
    except IsADirectoryError:
        raise ScenarioError(
            [("scenario", f"{file} is a folder, expected a YAML file")], str(file)
        ) from None
    except FileNotFoundError:
        raise ScenarioError(
            [("scenario", f"no such file: {file}; registered scenarios: {_listing()}")], str(file)
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError([("scenario", f"cannot read {file}: {exc}")], str(file)) from None
    return load_scenario_text(
        text, source=str(file), base_dir=file.resolve().parent, changes=changes
    )


def _data_folder() -> Traversable:
    return resources.files(_DATA_PACKAGE).joinpath(_DATA_FOLDER)


def _registered_files() -> dict[str, Traversable]:
    files: dict[str, Traversable] = {}
    for entry in _data_folder().iterdir():
        if entry.is_file() and entry.name.endswith(".yaml"):
            files[entry.name.removesuffix(".yaml")] = entry
    return dict(sorted(files.items(), key=lambda item: _natural_key(item[0])))


def _natural_key(name: str) -> list[int | str]:
    return [int(part) if part.isdigit() else part for part in re.split(r"(\d+)", name)]


def registered_names() -> list[str]:
    """Names of the registered scenarios, in natural order (``paper-fig2`` ... ``paper-fig9``)."""
    return list(_registered_files())


def _listing() -> str:
    return ", ".join(registered_names()) or "(none)"


def _load_registered(
    name: str, entry: Traversable, changes: Mapping[str, Any] | None = None
) -> Scenario:
    source = f"{_DATA_PACKAGE.replace('.', '/')}/{_DATA_FOLDER}/{entry.name}"
    return load_scenario_text(entry.read_text(encoding="utf-8"), source=source, changes=changes)


def load_scenario(
    name_or_path: str | os.PathLike[str], changes: Mapping[str, Any] | None = None
) -> Scenario:
    """A registered scenario by name (``"paper-fig2"``), or a scenario YAML file by path.

    A string that is a registered name loads that scenario; any other string, or a path
    object, is read as a file. ``changes`` are set by dotted path before it is validated
    (see :func:`load_scenario_text`).

    Raises:
        ScenarioError: If the name is not registered and no such file exists (the message
            lists the registered names), or the scenario is invalid.
    """
    if isinstance(name_or_path, str):
        files = _registered_files()
        if name_or_path in files:
            return _load_registered(name_or_path, files[name_or_path], changes)
        looks_like_path = (
            any(sep in name_or_path for sep in ("/", os.sep))
            or name_or_path.endswith(_SUFFIXES)
            or Path(name_or_path).exists()
        )
        if not looks_like_path:
            close = difflib.get_close_matches(name_or_path, list(files), n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ScenarioError(
                [
                    (
                        "scenario",
                        f"unknown scenario {name_or_path!r}{hint} "
                        f"(registered: {_listing()}; or give the path of a YAML file)",
                    )
                ],
                name_or_path,
            )
    return load_scenario_file(name_or_path, changes)


def list_scenarios() -> list[tuple[str, str]]:
    """``(name, description)`` of every registered scenario, in natural order."""
    return [
        (name, _load_registered(name, entry).description)
        for name, entry in _registered_files().items()
    ]
