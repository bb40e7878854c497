"""argparse types of the command line (numbers checked by f1_marl.validation, refused
with argparse's usage error naming the flag; IPOPT options) and their application."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from f1_marl.errors import InvalidParameterError
from f1_marl.ocp.solver import SolverOptions
from f1_marl.validation import whole_number


def checked(check: Callable[..., Any], **limits: Any) -> Callable[[str], Any]:
    """An argparse type: the text as a number (int for :func:`whole_number`, else
    float), refused with argparse's usage error naming the flag unless ``check``
    accepts it."""
    convert = int if check is whole_number else float

    def parse(text: str) -> Any:
        try:
            return check(convert(text), "the value", **limits)
        except (ValueError, InvalidParameterError) as exc:
            message = str(exc) if isinstance(exc, InvalidParameterError) else f"got {text!r}"
            raise argparse.ArgumentTypeError(message) from None

    return parse


def ipopt_option(text: str) -> tuple[str, int | float | str]:
    """``NAME=VALUE`` of ``--ipopt``: the value as an int, a float or a string."""
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    for kind in (int, float):
        try:
            return name, kind(value)
        except ValueError:
            pass
    return name, value


def with_ipopt(
    options: SolverOptions, ipopt: list[tuple[str, Any]] | None, max_iter: int | None
) -> SolverOptions:
    """``options`` with the command line's raw IPOPT options (``--ipopt``, added to its
    ``extra``) and iteration limit (``--max-iter``); unchanged when neither is given."""
    if ipopt:
        options = replace(options, extra={**options.extra, **dict(ipopt)})
    if max_iter is not None:
        options = replace(options, max_iter=max_iter)
    return options
