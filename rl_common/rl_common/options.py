"""Typed, validated keyword options for registries of environments and agents.

A component's options are the keyword-only arguments of its constructor, with their type
hints and defaults; registries, ROS parameters and command-line flags all derive from them.
"""

from __future__ import annotations

import inspect
import math
import re
import typing
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass
from typing import Any, TypeVar

T = TypeVar("T")

_SCALARS = (bool, int, float, str)


@dataclass(frozen=True)
class OptionSpec:
    """One option: its name, scalar type (bool, int, float or str) and default.

    ``optional`` is True when None is an accepted value (the hint is ``X | None`` or the
    seed's ``SeedLike``); ``default`` may then be None. ``arg`` is the constructor's
    argument name; ``name`` drops a trailing underscore (``lambda_`` is option ``lambda``).
    ``help`` is the argument's description from the ``Args:`` section of the docstring.
    """

    name: str
    type: type
    default: Any
    optional: bool = False
    arg: str = ""
    help: str = ""


def _scalar_type(hint: Any) -> tuple[type, bool]:
    args = typing.get_args(hint)
    if hint in _SCALARS:
        return hint, False
    if args:
        optional = type(None) in args
        for candidate in _SCALARS:
            if candidate in args:
                return candidate, optional
        # SeedLike = int | Generator | None: exposed as an optional int
        if any(a is int for a in args):
            return int, optional
    raise TypeError(f"unsupported option type {hint!r}")


def arg_docs(cls: Callable[..., Any]) -> dict[str, str]:
    """Return argument name -> one-line description from the ``Args:`` section of the docstring.

    Cross-reference roles (``:class:`X```) and literal quotes are dropped.
    """
    doc = inspect.getdoc(cls) or ""
    section = re.search(r"^Args:\n((?:[ ]+.*\n?|\n)+)", doc, re.M)
    if not section:
        return {}
    docs: dict[str, str] = {}
    for entry in re.finditer(r"^    (\w+): (.*(?:\n {8}.*)*)", section.group(1), re.M):
        text = re.sub(r":\w+:`([^`]+)`", r"\1", " ".join(entry.group(2).split()))
        docs[entry.group(1)] = text.replace("``", "")
    return docs


def option_specs(cls: Callable[..., Any], exclude: Collection[str] = ()) -> dict[str, OptionSpec]:
    """Return the keyword-only options of ``cls``'s constructor, minus ``exclude``."""
    init = cls.__init__ if inspect.isclass(cls) else cls
    hints = typing.get_type_hints(init)
    docs = arg_docs(cls)
    specs = {}
    for param in inspect.signature(init).parameters.values():
        if param.kind is not param.KEYWORD_ONLY or param.name in exclude:
            continue
        kind, optional = _scalar_type(hints[param.name])
        name = param.name.rstrip("_")
        specs[name] = OptionSpec(
            name, kind, param.default, optional, param.name, docs.get(param.name, "")
        )
    return specs


def lookup(table: Mapping[str, T], name: str, what: str) -> T:
    """Return ``table[name]``.

    Raises:
        ValueError: if ``name`` is not in the table; the message lists the valid names.
    """
    try:
        return table[name]
    except KeyError:
        valid = ", ".join(sorted(table))
        raise ValueError(f"unknown {what} {name!r}; valid names: {valid}") from None


def coerce(option: OptionSpec, value: Any, owner: str) -> Any:
    """Return ``value`` checked against ``option`` (an int is accepted for a float).

    A float option must be finite: no option takes NaN, and none needs an infinity (where
    an option can be off, 0 or -1 says so).

    Raises:
        TypeError: if the value has the wrong type.
        ValueError: if a float value is NaN or infinite.
    """
    if value is None and option.optional:
        return None
    if option.type is bool:
        ok = isinstance(value, bool)
    elif option.type is int:
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif option.type is float:
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    else:
        ok = isinstance(value, option.type)
    if not ok:
        raise TypeError(
            f"option {option.name!r} of {owner} must be {option.type.__name__}, "
            f"got {type(value).__name__} {value!r}"
        )
    if option.type is float and not math.isfinite(value):
        raise ValueError(f"option {option.name!r} of {owner} must be finite, got {value!r}")
    return value


def validate(specs: Mapping[str, OptionSpec], options: Mapping[str, Any], owner: str) -> dict:
    """Return ``options`` checked against ``specs``, keyed by constructor argument name.

    Raises:
        ValueError: if an option is unknown (the message lists the valid ones) or a float
            option is not finite.
        TypeError: if an option has the wrong type.
    """
    unknown = sorted(set(options) - set(specs))
    if unknown:
        raise ValueError(
            f"unknown option(s) {', '.join(unknown)} for {owner}; "
            f"valid options: {', '.join(sorted(specs)) or 'none'}"
        )
    return {
        specs[key].arg or key: coerce(specs[key], value, owner) for key, value in options.items()
    }


def format_value(value: Any) -> str:
    """Return ``value`` as a ROS parameter or a YAML file writes it (``true``, ``0.3``, ``''``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "none"
    if isinstance(value, str):
        return value if value else "''"
    return repr(value)


def describe(spec: OptionSpec) -> str:
    """Return ``NAME (TYPE, default VALUE): HELP`` for ``spec``."""
    return f"{spec.name} ({spec.type.__name__}, default {format_value(spec.default)}): {spec.help}"


def _grouped(pairs: list[tuple[str, str]]) -> dict[str, list[str]]:
    """Return value -> the owners that have it, in first-seen order, from (owner, value)."""
    groups: dict[str, list[str]] = {}
    for owner, value in pairs:
        groups.setdefault(value, []).append(owner)
    return groups


def describe_shared(owners: Mapping[str, Mapping[str, OptionSpec]], what: str) -> list[str]:
    """Return one entry per option of any of ``owners`` (owner name -> its options).

    Each entry is ``NAME (TYPE): HELP [defaults]``: where owners describe the option
    differently, each text is given with its owners; the defaults name the owners of each
    (``what`` names one owner, as in "every domain").
    """
    taken: dict[str, list[tuple[str, OptionSpec]]] = {}
    for owner, specs in owners.items():
        for name, spec in specs.items():
            taken.setdefault(name, []).append((owner, spec))
    entries = []
    for name in sorted(taken):
        pairs = taken[name]
        helps = _grouped([(owner, spec.help) for owner, spec in pairs])
        defaults = _grouped([(owner, format_value(spec.default)) for owner, spec in pairs])
        if len(helps) == 1:
            text = next(iter(helps))
        else:
            text = "; ".join(
                f"{', '.join(names)}: {help_.rstrip('.')}" for help_, names in helps.items()
            ) + "."
        if len(defaults) == 1 and len(pairs) == len(owners):
            where = f"default {next(iter(defaults))} (every {what})"
        else:
            where = "; ".join(
                f"default {value} for {', '.join(names)}" for value, names in defaults.items()
            )
        entries.append(f"{name} ({pairs[0][1].type.__name__}): {text} [{where}]")
    return entries
