"""Typed YAML loading with errors that name the offending key.

Files are loaded with Drake's ``pydrake.common.yaml.yaml_load_typed`` (the
``examples/hardware_sim`` idiom).  Before that, the raw YAML is checked
against the dataclass schema here so that a typo or a wrong type is reported
with its dotted path (``plant.time_step: expected a number, got 'abc'``)
instead of a bare exception from the loader.  The same checker converts
``--set dotted.key=value`` overrides.

Supported field types: bool, int, float, str, nested dataclasses, list[T],
dict[str, T], Optional[T] and Union[dataclasses...] (selected in YAML by a
``!ClassName`` tag, as in Drake).
"""

import dataclasses
import math
import typing
from pathlib import Path

import yaml

from thor_drake.errors import ThorInputError


class _Tagged:
    """A YAML node carrying a local tag such as ``!Grass``."""

    def __init__(self, tag, value):
        self.tag, self.value = tag, value


class _TagLoader(yaml.SafeLoader):
    pass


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


def parse_yaml(text: str, source: str):
    """Parses YAML text keeping ``!Tag`` markers; clear error on bad YAML."""
    try:
        return yaml.load(text, Loader=_TagLoader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" \
            if mark else ""
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        raise ThorInputError(f"{source}: malformed YAML{where}: {problem}") \
            from None


def read_text(path) -> str:
    path = Path(path)
    if not path.exists():
        raise ThorInputError(f"file not found: {path}")
    if path.is_dir():
        raise ThorInputError(f"{path} is a directory, not a file")
    try:
        return path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ThorInputError(f"cannot read {path}: {e}") from None


def _origin(tp):
    return typing.get_origin(tp)


def _union_members(tp):
    return [a for a in typing.get_args(tp) if a is not type(None)]


def _is_union(tp):
    import types

    return _origin(tp) in (typing.Union, types.UnionType)


def _type_name(tp):
    return getattr(tp, "__name__", str(tp))


def check(value, tp, path: str):
    """Checks ``value`` (parsed YAML) against type ``tp``.

    Returns the value converted to plain Python (tags resolved to
    ``(class, dict)`` for unions), raising ThorInputError naming ``path``.
    """
    where = path or "<top level>"
    if _is_union(tp):
        members = _union_members(tp)
        if value is None:
            if type(None) in typing.get_args(tp):
                return None
            raise ThorInputError(f"{where}: a value is required")
        if isinstance(value, _Tagged):
            for m in members:
                if _type_name(m) == value.tag:
                    return check(value.value if value.value is not None
                                 else {}, m, path)
            names = ", ".join("!" + _type_name(m) for m in members)
            raise ThorInputError(
                f"{where}: unknown type !{value.tag}; expected one of "
                f"{names}")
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
        raise ThorInputError(f"{where}: {value!r} matches none of "
                             f"{[_type_name(m) for m in members]}")
    if isinstance(value, _Tagged):
        raise ThorInputError(
            f"{where}: unexpected tag !{value.tag} (this field has one type, "
            f"{_type_name(tp)}; write it without a tag)")
    if dataclasses.is_dataclass(tp):
        if value is None:
            return {}
        if not isinstance(value, dict):
            raise ThorInputError(
                f"{where}: expected a mapping of {_type_name(tp)} fields, "
                f"got {value!r}")
        hints = typing.get_type_hints(tp)
        fields = {f.name for f in dataclasses.fields(tp)}
        for key in value:
            if key not in fields:
                close = ", ".join(sorted(fields))
                raise ThorInputError(
                    f"unknown key '{_join(path, key)}' (valid keys: {close})")
        return {k: check(v, hints[k], _join(path, k))
                for k, v in value.items()}
    origin = _origin(tp)
    if origin in (list, typing.List):
        (inner,) = typing.get_args(tp) or (typing.Any,)
        if not isinstance(value, list):
            raise ThorInputError(f"{where}: expected a list, got {value!r}")
        return [check(v, inner, f"{where}[{i}]") for i, v in
                enumerate(value)]
    if origin in (dict, typing.Dict):
        _, inner = typing.get_args(tp)
        if not isinstance(value, dict):
            raise ThorInputError(f"{where}: expected a mapping, got "
                                 f"{value!r}")
        return {k: check(v, inner, _join(path, str(k)))
                for k, v in value.items()}
    if tp is bool:
        if not isinstance(value, bool):
            raise ThorInputError(f"{where}: expected true/false, got "
                                 f"{value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ThorInputError(f"{where}: expected an integer, got "
                                 f"{value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ThorInputError(f"{where}: expected a number, got "
                                 f"{value!r}")
        if not math.isfinite(value):
            raise ThorInputError(f"{where}: must be finite, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ThorInputError(f"{where}: expected a string, got "
                                 f"{value!r}")
        return value
    return value


def _join(path, key):
    return f"{path}.{key}" if path else str(key)


def load_typed(schema, *, text: str, source: str, defaults=None):
    """Checks then loads YAML ``text`` into dataclass ``schema``.

    Args:
        schema: the dataclass type.
        text: YAML text.
        source: a name for messages (usually the file name).
        defaults: an instance whose values are used for missing keys.
    """
    from pydrake.common.yaml import yaml_load_typed

    raw = parse_yaml(text, source)
    if raw is None:
        raw = {}
    if not isinstance(raw, dict):
        raise ThorInputError(f"{source}: expected a mapping at the top level")
    raw = {k: v for k, v in raw.items() if not str(k).startswith("_")}
    try:
        check(raw, schema, "")
    except ThorInputError as e:
        raise ThorInputError(f"{source}: {e}") from None
    try:
        return yaml_load_typed(schema=schema, data=text,
                               defaults=defaults if defaults is not None
                               else schema())
    except (RuntimeError, ValueError, TypeError) as e:
        raise ThorInputError(f"{source}: {e}") from None


def apply_override(obj, dotted: str, value_text: str):
    """Sets ``obj.<dotted>`` from a YAML scalar/flow text, type-checked.

    Example: ``apply_override(scenario, "plant.time_step", "0.002")``.
    """
    if not dotted or any(not part for part in dotted.split(".")):
        raise ThorInputError(f"--set: bad key {dotted!r}")
    parts = dotted.split(".")
    target = obj
    for i, part in enumerate(parts):
        if not dataclasses.is_dataclass(target):
            raise ThorInputError(
                f"--set {dotted}: '{'.'.join(parts[:i])}' has no fields")
        names = {f.name for f in dataclasses.fields(target)}
        if part not in names:
            raise ThorInputError(
                f"--set: unknown key '{'.'.join(parts[:i + 1])}' "
                f"(valid keys: {', '.join(sorted(names))})")
        if i == len(parts) - 1:
            hints = typing.get_type_hints(type(target))
            value = parse_yaml(value_text, f"--set {dotted}")
            tp = hints[part]
            check(value, tp, dotted)
            if dataclasses.is_dataclass(tp) or _is_union(tp) and any(
                    dataclasses.is_dataclass(m) for m in _union_members(tp)):
                # Whole sub-configs go through Drake's loader.
                from pydrake.common.yaml import yaml_load_typed

                holder = dataclasses.make_dataclass(
                    "_Holder", [("x", tp, dataclasses.field(
                        default_factory=lambda: getattr(target, part)))])
                loaded = yaml_load_typed(schema=holder,
                                         data=f"x: {value_text}")
                setattr(target, part, loaded.x)
            else:
                setattr(target, part, _coerce(value, tp))
            return
        target = getattr(target, part)
        if target is None:
            raise ThorInputError(
                f"--set {dotted}: '{'.'.join(parts[:i + 1])}' is not set "
                "in the scenario; set it in the file first")


def _coerce(value, tp):
    if tp is float:
        return float(value)
    if _origin(tp) is list and typing.get_args(tp) == (float,):
        return [float(v) for v in value]
    return value
