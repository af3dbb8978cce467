"""Command-line options derived from a training config dataclass (CleanRL's ``Args`` style).

A bench or script that trains with a config declares no option of its own for the config's
fields: :func:`add_config_arguments` adds one ``--field-name`` per field, with the field's type,
its default and its ``:param:`` documentation as help, and :func:`config_from_args` builds the
config back from the parsed namespace. The config's defaults are the command line's defaults.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import re
import typing
from typing import Any, TypeVar

from skillbank.skills.config import REWARD_MODES

C = TypeVar("C")

_PARAM = re.compile(r"^\s*:param (\w+):(.*(?:\n(?!\s*:param )(?!\s*$).*)*)", re.MULTILINE)


def field_docs(cls: type) -> dict[str, str]:
    """``{field: text}`` from the ``:param field:`` lines of ``cls``'s and its bases'
    docstrings (the most derived class's text wins), whitespace collapsed."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        doc = inspect.getdoc(klass) if klass.__doc__ else None
        for name, text in _PARAM.findall(doc or ""):
            docs[name] = " ".join(text.split())
    return docs


def _int_tuple(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"expected integers like 300,200,100: {text!r}") from exc


def add_config_arguments(parser: argparse.ArgumentParser, cls: type) -> None:
    """One option per field of the dataclass ``cls``: ``--name-with-dashes``, its type (bools
    as ``--x/--no-x``, integer tuples as ``300,200,100``), its default, its ``:param:`` help."""
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        default: Any = f.default
        if default is dataclasses.MISSING:
            raise TypeError(f"{cls.__name__}.{f.name}: a config field needs a default")
        flag = "--" + f.name.replace("_", "-")
        text = docs.get(f.name, "").replace("%", "%%")  # argparse formats help with %
        if hint is bool:
            parser.add_argument(
                flag,
                action=argparse.BooleanOptionalAction,
                default=default,
                help=f"{text} (default: {'yes' if default else 'no'})",
            )
            continue
        kwargs: dict[str, Any] = {"default": default, "help": f"{text} (default: %(default)s)"}
        if typing.get_origin(hint) is tuple:
            kwargs["type"] = _int_tuple
            kwargs["help"] = f"{text} (default: {','.join(map(str, default))})"
        elif hint in (int, float, str):
            kwargs["type"] = hint
        else:
            raise TypeError(f"{cls.__name__}.{f.name}: no command-line form for {hint!r}")
        if f.name == "reward_mode":
            kwargs["choices"] = REWARD_MODES
        parser.add_argument(flag, **kwargs)


def config_from_args(cls: type[C], args: argparse.Namespace) -> C:
    """The config ``cls`` from the options :func:`add_config_arguments` added to ``args``."""
    return cls(**{f.name: getattr(args, f.name) for f in dataclasses.fields(cls)})  # type: ignore[arg-type]
