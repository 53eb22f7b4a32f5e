"""Typed YAML loading with errors that name the offending key.

Files are loaded with Drake's ``pydrake.common.yaml.yaml_load_typed`` (the
``examples/hardware_sim`` idiom).  Before that, the raw YAML is checked
against the dataclass schema here so that a typo or a wrong type is reported
with its dotted path (``plant.time_step: expected a number, got 'abc'``)
instead of a bare exception from the loader.  ``--set dotted.key=value``
overrides are checked the same way and merged into the parsed file; the
merged, checked data is what Drake loads, once.

Parsing reads YAML 1.2 floats (``1e9``; PyYAML alone reads YAML 1.1, where
that is a string), refuses documents nested deeper than
:data:`MAX_YAML_DEPTH` before PyYAML's recursive composer sees them, and
bounds the text size and the alias-expanded node count.  Bad values are
quoted cut to :data:`MAX_QUOTED_CHARS` characters.

Supported field types: bool, int, float, str, nested dataclasses, list[T],
dict[str, T], Optional[T] and Union[dataclasses...] (selected in YAML by a
``!ClassName`` tag, as in Drake).
"""

import contextlib
import dataclasses
import math
import re
import typing
from pathlib import Path

import yaml

from thor_drake.errors import ThorInputError


#: Deepest nesting of mappings and lists accepted in a YAML document.  The
#: deepest scenario (``controller: !WholeBodyQp {stand: {...}}`` inside an
#: override) nests 4 levels; 64 is far beyond any real file and far below
#: Python's recursion limit, which PyYAML's composer and the type checker
#: would otherwise hit (about 1000 levels) with a RecursionError.
MAX_YAML_DEPTH = 64
#: Most YAML nodes (scalars, lists, mappings) a document may expand to,
#: aliases counted at every use.  The largest shipped file has a few hundred
#: nodes; the bound stops "billion laughs" alias bombs before they are
#: expanded.
MAX_YAML_NODES = 100_000
#: Largest YAML text read (bytes): shipped files are a few kB.
MAX_YAML_BYTES = 1 << 20
#: Bad values are quoted in messages up to this many characters.
MAX_QUOTED_CHARS = 60
#: Seeds must fit Drake's RandomGenerator, which keeps 32 bits: larger
#: seeds would alias smaller ones.
MAX_RANDOM_SEED = 2**32 - 1


def cut(text: str) -> str:
    """``text`` cut to :data:`MAX_QUOTED_CHARS` characters."""
    text = str(text)
    if len(text) > MAX_QUOTED_CHARS:
        text = text[:MAX_QUOTED_CHARS - 3] + "..."
    return text


def short(value) -> str:
    """``repr(value)`` cut to :data:`MAX_QUOTED_CHARS` characters."""
    return cut(repr(value))


def check_seed(name: str, value) -> int:
    """A random seed in [0, :data:`MAX_RANDOM_SEED`]."""
    if isinstance(value, bool) or not isinstance(value, int) or not \
            0 <= value <= MAX_RANDOM_SEED:
        raise ThorInputError(f"{name} must be an integer in [0, 2^32 - 1] "
                             f"(Drake's random generator keeps 32 bits), "
                             f"got {short(value)}")
    return value


def check_count(name: str, value, lo: int, hi: int) -> int:
    """An integer count (repeats, ticks) in [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, int) or not \
            lo <= value <= hi:
        raise ThorInputError(f"{name} must be an integer in [{lo}, {hi}], "
                             f"got {short(value)}")
    return value


def check_plot_path(path, name: str = "--plot"):
    """Fails before any work if matplotlib cannot write ``path``'s format.

    The format comes from the suffix (none: PNG), as in ``savefig``.
    """
    from matplotlib.figure import Figure

    suffix = Path(path).suffix.lstrip(".").lower()
    formats = Figure().canvas.get_supported_filetypes()
    if suffix and suffix not in formats:
        raise ThorInputError(
            f"{name} {path}: unknown image format '.{cut(suffix)}' "
            f"(matplotlib writes {', '.join(sorted(formats))})")
    return path


@contextlib.contextmanager
def writing(path):
    """Turns an OSError while writing ``path`` (a full disk, a special
    file system) into ThorInputError "cannot write PATH: reason"."""
    try:
        yield
    except OSError as e:
        raise ThorInputError(
            f"cannot write {path}: {e.strerror or e}") from None


class _Tagged:
    """A YAML node carrying a local tag such as ``!Grass``."""

    def __init__(self, tag, value):
        self.tag, self.value = tag, value

    def __repr__(self):
        return f"!{self.tag} {self.value!r}"


#: YAML 1.2 floats: PyYAML resolves the YAML 1.1 set, in which ``1e9`` and
#: ``3e4`` (no dot) are strings.
_FLOAT_1_2 = re.compile(r"""^(?:
    [-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+
  | [-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?
  )$""", re.X)


class _PlainLoader(yaml.SafeLoader):
    """SafeLoader that also reads YAML 1.2 floats such as ``1e9``."""


_PlainLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_1_2,
                                   list("-+0123456789."))


class _TagLoader(_PlainLoader):
    """Also keeps local ``!Tag`` markers as :class:`_Tagged`."""


def _construct_tagged(loader, tag_suffix, node):
    if isinstance(node, yaml.MappingNode):
        value = loader.construct_mapping(node, deep=True)
    elif isinstance(node, yaml.SequenceNode):
        value = loader.construct_sequence(node, deep=True)
    else:
        value = loader.construct_scalar(node)
        value = None if value in ("", None) else value
    return _Tagged(tag_suffix, value)


_TagLoader.add_multi_constructor("!", _construct_tagged)


class _Dumper(yaml.SafeDumper):
    """Writes checked data back as YAML, ``!Tag`` markers included."""


_Dumper.add_representer(
    _Tagged, lambda d, t: d.represent_mapping("!" + t.tag, t.value or {}))


def _yaml_error(e, source):
    mark = getattr(e, "problem_mark", None)
    where = f" (line {mark.line + 1}, column {mark.column + 1})" \
        if mark else ""
    problem = getattr(e, "problem", None) or str(e).splitlines()[0]
    return ThorInputError(f"{source}: malformed YAML{where}: {problem}")


def _check_depth(text, source, loader):
    """Counts nesting on the event stream (PyYAML's parser is iterative,
    its composer recursive) so that deep documents fail cleanly."""
    depth = 0
    for event in yaml.parse(text, Loader=loader):
        if isinstance(event, (yaml.MappingStartEvent,
                              yaml.SequenceStartEvent)):
            depth += 1
            if depth > MAX_YAML_DEPTH:
                mark = event.start_mark
                raise ThorInputError(
                    f"{source}: YAML nested deeper than {MAX_YAML_DEPTH} "
                    f"levels (line {mark.line + 1}, column "
                    f"{mark.column + 1})")
        elif isinstance(event, (yaml.MappingEndEvent,
                                yaml.SequenceEndEvent)):
            depth -= 1


def _expanded_size(node, memo, source) -> int:
    key = id(node)
    if key in memo:
        if memo[key] is None:
            raise ThorInputError(f"{source}: a YAML alias refers to a node "
                                 "that contains it (recursive data)")
        return memo[key]
    memo[key] = None
    if isinstance(node, yaml.MappingNode):
        n = 1 + sum(_expanded_size(k, memo, source)
                    + _expanded_size(v, memo, source) for k, v in node.value)
    elif isinstance(node, yaml.SequenceNode):
        n = 1 + sum(_expanded_size(v, memo, source) for v in node.value)
    else:
        n = 1
    memo[key] = n
    return n


def parse_yaml(text: str, source: str, *, tags: bool = True):
    """Parses YAML text; a clear error on bad or oversized YAML.

    Floats follow YAML 1.2 (``1e9`` is a number).  With ``tags``, local
    ``!Tag`` markers are kept as :class:`_Tagged`; without, they are an
    error of the YAML loader.

    Raises:
        ThorInputError: malformed YAML, more than :data:`MAX_YAML_BYTES`,
            nesting deeper than :data:`MAX_YAML_DEPTH` or more than
            :data:`MAX_YAML_NODES` nodes.
    """
    loader_cls = _TagLoader if tags else _PlainLoader
    if len(text) > MAX_YAML_BYTES:
        raise ThorInputError(f"{source}: larger than {MAX_YAML_BYTES} "
                             "bytes")
    try:
        _check_depth(text, source, loader_cls)
        loader = loader_cls(text)
        try:
            node = loader.get_single_node()
            if node is None:
                return None
            if _expanded_size(node, {}, source) > MAX_YAML_NODES:
                raise ThorInputError(
                    f"{source}: YAML expands to more than {MAX_YAML_NODES} "
                    "values (check its aliases)")
            return loader.construct_document(node)
        finally:
            loader.dispose()
    except yaml.YAMLError as e:
        raise _yaml_error(e, source) from None


def read_text(path) -> str:
    """The text of a user's file; ThorInputError if it cannot be read."""
    path = Path(path)
    if not path.exists():
        raise ThorInputError(f"file not found: {path}")
    if path.is_dir():
        raise ThorInputError(f"{path} is a directory, not a file")
    try:
        if path.is_file() and path.stat().st_size > MAX_YAML_BYTES:
            raise ThorInputError(f"{path}: larger than {MAX_YAML_BYTES} "
                                 "bytes")
        with open(path, encoding="utf-8") as f:
            text = f.read(MAX_YAML_BYTES + 1)
    except (OSError, UnicodeDecodeError) as e:
        reason = getattr(e, "strerror", None) or e
        raise ThorInputError(f"cannot read {path}: {reason}") from None
    if len(text) > MAX_YAML_BYTES:
        raise ThorInputError(f"{path}: larger than {MAX_YAML_BYTES} bytes")
    return text


def _origin(tp):
    return typing.get_origin(tp)


def _union_members(tp):
    return [a for a in typing.get_args(tp) if a is not type(None)]


def _is_union(tp):
    import types

    return _origin(tp) in (typing.Union, types.UnionType)


def _type_name(tp):
    return getattr(tp, "__name__", str(tp))


def _dataclass_union(tp) -> bool:
    """A union whose members are all dataclasses (chosen by ``!Tag``)."""
    return _is_union(tp) and all(dataclasses.is_dataclass(m)
                                 for m in _union_members(tp))


def _tag_member(tp, tag):
    for m in _union_members(tp):
        if _type_name(m) == tag:
            return m
    return None


def check(value, tp, path: str):
    """Checks ``value`` (parsed YAML) against type ``tp``.

    Returns the value converted to plain Python, with the ``!Tag`` of a
    union member kept as :class:`_Tagged`, raising ThorInputError naming
    ``path`` (the dotted key as the user writes it).
    """
    where = path or "<top level>"
    if _is_union(tp):
        members = _union_members(tp)
        optional = type(None) in typing.get_args(tp)
        if value is None:
            if optional:
                return None
            raise ThorInputError(f"{where}: a value is required")
        if isinstance(value, _Tagged):
            m = _tag_member(tp, value.tag)
            if m is None or not dataclasses.is_dataclass(m):
                names = ", ".join("!" + _type_name(m) for m in members
                                  if dataclasses.is_dataclass(m))
                raise ThorInputError(
                    f"{where}: unknown type !{cut(value.tag)}"
                    f"; expected one of {names}")
            if value.value is None:
                raise ThorInputError(
                    f"{where}: !{value.tag} needs a mapping of its fields; "
                    f"write '!{value.tag} {{}}' for its defaults")
            if len(members) == 1:
                # Optional[dataclass]: Drake takes no tag there.
                return check(value.value, m, path)
            return _Tagged(value.tag, check(value.value, m, path))
        if len(members) == 1:
            return check(value, members[0], path)
        if all(dataclasses.is_dataclass(m) for m in members):
            # Untagged: Drake takes the first member.
            return check(value, members[0], path)
        for m in members:
            try:
                return check(value, m, path)
            except ThorInputError:
                pass
        raise ThorInputError(f"{where}: {short(value)} matches none of "
                             f"{[_type_name(m) for m in members]}")
    if isinstance(value, _Tagged):
        raise ThorInputError(
            f"{where}: unexpected tag !{cut(value.tag)} (this "
            "field has one type; write it without a tag)")
    if dataclasses.is_dataclass(tp):
        if value is None:
            raise ThorInputError(
                f"{where}: expected a mapping of fields, got nothing "
                f"(write '{path or 'key'}: {{}}' for the defaults)")
        if not isinstance(value, dict):
            raise ThorInputError(
                f"{where}: expected a mapping of fields, got "
                f"{short(value)}")
        hints = typing.get_type_hints(tp)
        fields = {f.name for f in dataclasses.fields(tp)}
        for key in value:
            if key not in fields:
                close = ", ".join(sorted(fields))
                raise ThorInputError(
                    f"unknown key {short(_join(path, key))} (valid keys: "
                    f"{close})")
        return {k: check(v, hints[k], _join(path, k))
                for k, v in value.items()}
    origin = _origin(tp)
    if origin in (list, typing.List):
        (inner,) = typing.get_args(tp) or (typing.Any,)
        if not isinstance(value, list):
            raise ThorInputError(f"{where}: expected a list, got "
                                 f"{short(value)}")
        return [check(v, inner, f"{where}[{i}]") for i, v in
                enumerate(value)]
    if origin in (dict, typing.Dict):
        _, inner = typing.get_args(tp)
        if not isinstance(value, dict):
            raise ThorInputError(f"{where}: expected a mapping, got "
                                 f"{short(value)}")
        return {k: check(v, inner, _join(path, str(k)))
                for k, v in value.items()}
    if tp is bool:
        if not isinstance(value, bool):
            raise ThorInputError(f"{where}: expected true/false, got "
                                 f"{short(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ThorInputError(f"{where}: expected an integer, got "
                                 f"{short(value)}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ThorInputError(f"{where}: expected a number, got "
                                 f"{short(value)}")
        if not math.isfinite(value):
            raise ThorInputError(f"{where}: must be finite, got "
                                 f"{short(value)}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ThorInputError(f"{where}: expected a string, got "
                                 f"{short(value)}")
        return value
    return value


def _join(path, key):
    return f"{path}.{key}" if path else str(key)


def load_typed(schema, *, text: str, source: str, overrides=()):
    """Checks then loads YAML ``text`` into dataclass ``schema``.

    The text is parsed and type-checked here, ``--set`` overrides are
    merged into it, and the checked data is handed, as canonical YAML, to
    Drake's ``yaml_load_typed``.  An empty or comment-only text gives the
    defaults.

    Args:
        schema: the dataclass type.
        text: YAML text.
        source: a name for messages (usually the file name).
        overrides: ``"dotted.key=value"`` strings (the CLI's ``--set``).
    """
    from pydrake.common.yaml import yaml_load_typed

    raw = parse_yaml(text, source)
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ThorInputError(f"{source}: expected a mapping at the top level"
                             f", got {short(raw)}")
    raw = {k: v for k, v in raw.items() if not str(k).startswith("_")}
    try:
        check(raw, schema, "")
    except ThorInputError as e:
        raise ThorInputError(f"{source}: {e}") from None
    for item in overrides:
        key, sep, value = item.partition("=")
        if not sep:
            raise ThorInputError(
                f"--set expects dotted.key=value, got {short(item)}")
        merge_override(raw, schema, key.strip(), value.rstrip())
    try:
        checked = check(raw, schema, "")
    except ThorInputError as e:
        raise ThorInputError(f"{source}: {e}") from None
    data = yaml.dump(checked, Dumper=_Dumper, sort_keys=False)
    try:
        return yaml_load_typed(schema=schema, data=data, defaults=schema())
    except (RuntimeError, ValueError, TypeError) as e:
        raise ThorInputError(f"{source}: {e}") from None


def merge_override(raw: dict, schema, dotted: str, value_text: str):
    """Merges ``--set dotted.key=value`` into parsed YAML ``raw``.

    The value is YAML on one line (flow style for mappings and lists),
    type-checked against the field.  Keys inside a block the file does not
    set (an optional ``push``, a default tagged union) create it with its
    defaults.  Example: ``merge_override(raw, Scenario, "plant.time_step",
    "0.002")``.
    """
    flag = f"--set {cut(dotted)}"
    if not dotted or any(not part for part in dotted.split(".")):
        raise ThorInputError(f"--set: bad key {short(dotted)}")
    if "\n" in value_text or "\r" in value_text:
        raise ThorInputError(
            f"{flag}: the value must be on one line (write mappings in flow "
            f"style, e.g. --set 'plant={{time_step: 0.002}}')")
    value_text = value_text.strip()
    parts = dotted.split(".")
    container, cls, default = raw, schema, schema()
    for i, part in enumerate(parts):
        names = {f.name for f in dataclasses.fields(cls)}
        if part not in names:
            raise ThorInputError(
                f"--set: unknown key {short('.'.join(parts[:i + 1]))} "
                f"(valid keys: {', '.join(sorted(names))})")
        tp = typing.get_type_hints(cls)[part]
        if i == len(parts) - 1:
            value = parse_yaml(value_text, flag)
            try:
                check(value, tp, dotted)
            except ThorInputError as e:
                raise ThorInputError(f"--set {e}") from None
            container[part] = value
            return
        here = ".".join(parts[:i + 1])
        sub_default = getattr(default, part)
        existing = container.get(part)
        if _dataclass_union(tp):
            if isinstance(existing, _Tagged):
                sub_cls = _tag_member(tp, existing.tag)
                if sub_cls is None:
                    raise ThorInputError(
                        f"{flag}: '{here}' has an unknown type "
                        f"!{cut(existing.tag)}")
                if existing.value is None:
                    existing.value = {}
                node = existing.value
            elif isinstance(existing, dict):
                sub_cls, node = _union_members(tp)[0], existing
            elif existing is None:
                sub_cls = (type(sub_default) if sub_default is not None
                           else _union_members(tp)[0])
                node = {}
                members = _union_members(tp)
                container[part] = (node if len(members) == 1 else
                                   _Tagged(_type_name(sub_cls), node))
            else:
                node = None
        elif dataclasses.is_dataclass(tp):
            sub_cls = tp
            if existing is None:
                container[part] = node = {}
            else:
                node = existing
        else:
            raise ThorInputError(f"{flag}: '{here}' has no fields")
        if not isinstance(node, dict):
            raise ThorInputError(
                f"{flag}: '{here}' is {short(existing)} in the scenario, "
                "not a mapping of fields")
        default = (sub_default if isinstance(sub_default, sub_cls)
                   else sub_cls())
        container, cls = node, sub_cls
