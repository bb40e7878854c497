"""argparse types of the command line: numbers checked by f1_marl.validation, refused
with argparse's usage error naming the flag."""

from __future__ import annotations

import argparse
from collections.abc import Callable
from typing import Any

from f1_marl.errors import InvalidParameterError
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
