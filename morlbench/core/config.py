"""Frozen, typed, documented configs and the ``--set key=value`` overrides that act on them.

An algorithm's ``Config`` is a ``@dataclass(frozen=True, slots=True, kw_only=True)`` whose
fields each carry a docstring on the line below them; :func:`field_docs` reads those
docstrings (they feed ``--set help``, the manifest and the report appendix). Overrides are
parsed as TOML literals and checked against the field types; nothing is ever ``eval``-ed.
"""

from __future__ import annotations

import ast
import contextlib
import dataclasses
import difflib
import functools
import hashlib
import inspect
import json
import math
import sys
import textwrap
import types
from collections.abc import Iterable, Mapping
from typing import Any, Literal, Union, get_args, get_origin, get_type_hints

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


class ConfigError(ValueError):
    """A bad config key or value. The CLI turns it into exit code 2."""


@dataclasses.dataclass(frozen=True, slots=True)
class FieldInfo:
    """One documented config field."""

    name: str
    type: Any
    default: Any
    doc: str

    @property
    def type_name(self) -> str:
        return _type_name(self.type)


def _type_name(tp: Any) -> str:
    if tp is type(None):
        return "None"
    origin = get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in get_args(tp))
    if origin in (Union, types.UnionType):
        return " | ".join(_type_name(a) for a in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"tuple[{_type_name(args[0])}, ...]"
        return "tuple[" + ", ".join(_type_name(a) for a in args) + "]"
    return getattr(tp, "__name__", str(tp))


@functools.cache
def field_docs(cls: type) -> dict[str, str]:
    """Docstrings written on the line after each field of a dataclass (and its bases)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if klass is object or not dataclasses.is_dataclass(klass):
            continue
        try:
            source = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        tree = ast.parse(source)
        class_def = next(n for n in tree.body if isinstance(n, ast.ClassDef))
        body = class_def.body
        for node, nxt in zip(body, [*body[1:], None], strict=True):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(nxt, ast.Expr)
                and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)
            ):
                docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def fields(cls_or_cfg: Any) -> list[FieldInfo]:
    """The documented fields of a config class or instance, in declaration order."""
    cls = cls_or_cfg if isinstance(cls_or_cfg, type) else type(cls_or_cfg)
    hints = get_type_hints(cls)
    docs = field_docs(cls)
    out = []
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = dataclasses.MISSING
        out.append(FieldInfo(f.name, hints[f.name], default, docs.get(f.name, "")))
    return out


def _coerce(value: Any, tp: Any, key: str) -> Any:
    """Check ``value`` against the annotation ``tp``; convert where it is lossless."""
    origin = get_origin(tp)
    if tp is Any:
        return value
    if tp is type(None):
        if value is None or (isinstance(value, str) and value.lower() in ("none", "null")):
            return None
        raise ConfigError(f"{key}: expected None, got {value!r}")
    if origin in (Union, types.UnionType):
        for arg in get_args(tp):
            try:
                return _coerce(value, arg, key)
            except ConfigError:
                continue
        raise ConfigError(f"{key}: {value!r} is not a valid {_type_name(tp)}")
    if origin is Literal:
        allowed = get_args(tp)
        if value in allowed:
            return value
        hint = difflib.get_close_matches(str(value), [str(a) for a in allowed], n=1)
        extra = f" (did you mean {hint[0]!r}?)" if hint else ""
        raise ConfigError(f"{key}: {value!r} is not one of {', '.join(map(repr, allowed))}{extra}")
    if origin is tuple:
        return _coerce_tuple(value, get_args(tp), key)
    return _coerce_scalar(value, tp, key)


def _coerce_tuple(value: Any, args: tuple[Any, ...], key: str) -> tuple[Any, ...]:
    if not isinstance(value, (list, tuple)):
        raise ConfigError(f"{key}: expected a list, got {value!r}")
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(_coerce(v, args[0], key) for v in value)
    if len(args) != len(value):
        raise ConfigError(f"{key}: expected {len(args)} values, got {len(value)}")
    return tuple(_coerce(v, a, key) for v, a in zip(value, args, strict=True))


def _coerce_scalar(value: Any, tp: Any, key: str) -> Any:
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise ConfigError(f"{key}: expected true or false, got {value!r}")
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ConfigError(f"{key}: expected an integer, got {value!r}")
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise ConfigError(f"{key}: expected a number, got {value!r}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise ConfigError(f"{key}: expected a string, got {value!r}")
    raise ConfigError(f"{key}: unsupported config type {_type_name(tp)}")


def parse_literal(text: str) -> Any:
    """Parse a ``--set`` value as a TOML literal (``3e-4``, ``true``, ``[1, 2]``, ``"x"``).

    A bare word that is not valid TOML (``gaussian``) is returned as a string.
    """
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if text and all(c.isalnum() or c in "-_.:/+" for c in text):
            return text
        if "," in text:  # a bare comma list, e.g. weight=0.3,0.7, is the array [0.3, 0.7]
            with contextlib.suppress(tomllib.TOMLDecodeError):
                return tomllib.loads(f"v = [{text}]")["v"]
        raise ConfigError(
            f"cannot parse value {text!r}: use TOML syntax, e.g. 3e-4, true, [1, 2], \"text\""
        ) from None


def parse_assignments(items: Iterable[str]) -> dict[str, Any]:
    """``["lr=3e-4", "z_dim=150"]`` -> ``{"lr": 0.0003, "z_dim": 150}`` (values not yet type-checked)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key or not key.replace("_", "").replace(".", "").replace("-", "").isalnum():
            raise ConfigError(f"malformed --set {item!r}: expected key=value, e.g. --set lr=3e-4")
        out[key] = parse_literal(text.strip())
    return out


def closest_key(word: str, keys: Iterable[str]) -> str | None:
    """The key a mistyped ``word`` most likely meant, or ``None`` when none is close.

    In order: the same key in another case or with ``-`` / ``_`` / no separators
    (``Z_DIM``, ``z-dim``, ``zdim`` -> ``z_dim``); a key spelt by the word's initials or whose
    initials spell the word (``learning_rate`` -> ``lr``); a key starting with the word or the word
    starting with it (``hidden`` -> ``hidden_dim``); the closest spelling (``log_evry`` -> ``log_every``).
    """
    keys = list(keys)

    def norm(text: str) -> str:
        return text.lower().replace("-", "").replace("_", "")

    def initials(text: str) -> str:
        parts = [p for p in text.lower().replace("-", "_").split("_") if p]
        return "".join(p[0] for p in parts) if len(parts) > 1 else ""

    low = word.lower().replace("-", "_")
    for match in (
        lambda k: k.lower() == low,
        lambda k: norm(k) == norm(word),
        lambda k: bool(initials(word)) and k.lower() == initials(word),
        lambda k: bool(initials(k)) and initials(k) == low,
        lambda k: len(low) >= 3 and (k.lower().startswith(low) or low.startswith(k.lower())),
    ):
        hits = [k for k in keys if match(k)]
        if len(hits) == 1:
            return hits[0]
    by_lower = {k.lower(): k for k in keys}
    hit = difflib.get_close_matches(low, list(by_lower), n=1, cutoff=0.6)
    return by_lower[hit[0]] if hit else None


def replace(cfg: Any, overrides: Mapping[str, Any], *, source: str = "--set") -> Any:
    """A copy of ``cfg`` with type-checked overrides; unknown keys fail with the closest key."""
    infos = {f.name: f for f in fields(cfg)}
    checked: dict[str, Any] = {}
    for key, value in overrides.items():
        if key not in infos:
            hint = closest_key(key, infos)
            extra = f"; did you mean {hint!r}?" if hint else ""
            raise ConfigError(
                f"{source}: unknown key {key!r} for {type(cfg).__module__.rsplit('.', 1)[-1]}{extra} "
                f"(valid keys: {', '.join(sorted(infos))})"
            )
        checked[key] = _coerce(value, infos[key].type, key)
    try:
        return dataclasses.replace(cfg, **checked)
    except (ValueError, TypeError) as err:
        raise ConfigError(f"{source}: {err}") from err


def to_dict(cfg: Any) -> dict[str, Any]:
    """Plain, JSON-ready dict of a config (tuples become lists)."""

    def plain(v: Any) -> Any:
        if isinstance(v, tuple):
            return [plain(x) for x in v]
        if isinstance(v, float) and not math.isfinite(v):
            return str(v)
        return v

    return {k: plain(v) for k, v in dataclasses.asdict(cfg).items()}


def stable_hash(obj: Any, length: int = 10) -> str:
    """Short sha256 of the canonical JSON of ``obj``."""
    blob = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()[:length]


def describe(cls: type) -> list[tuple[str, str, str, str]]:
    """(name, type, default, doc) rows for ``--set help``."""
    rows = []
    for f in fields(cls):
        default = "required" if f.default is dataclasses.MISSING else repr(f.default)
        rows.append((f.name, f.type_name, default, f.doc))
    return rows


__all__ = [
    "ConfigError",
    "FieldInfo",
    "closest_key",
    "describe",
    "field_docs",
    "fields",
    "parse_assignments",
    "parse_literal",
    "replace",
    "stable_hash",
    "to_dict",
]
