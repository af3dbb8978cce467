"""The composition methods, defined once (plain Python, importable by the runtime and the CLI).

``max`` (the thesis' method), ``average`` and ``soft`` (see :mod:`skillbank.runtime.combine`
and theory sec. 4). The API's schema, the CLI's choices, the library's options and the
downloaded runtime all take them from here, and check a method with :func:`check_method`.
"""

from __future__ import annotations

from typing import Literal, get_args

from skillbank.errors import ConfigError

Method = Literal["max", "average", "soft"]
METHODS: tuple[str, ...] = get_args(Method)


def check_method(method: object, error: type[Exception] = ConfigError) -> str:
    """``method`` if it names a composition method; ``error`` saying which ones otherwise."""
    if method not in METHODS:
        raise error(f"unknown composition method {method!r} (use one of {', '.join(METHODS)})")
    return str(method)
