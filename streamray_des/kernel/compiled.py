"""Compiled rules with a Python host: one function, called from compiled and Python code.

A timing rule that compiled code needs is a numba function (`@njit(inline="always")`), which
compiled callers inline. Python callers that run once per group or access take its pure Python
form, `python_of(rule)`, rather than paying numba's dispatch on every call: the same source,
so the rule is still written once. With ``NUMBA_DISABLE_JIT=1`` the rule is a plain function
and `python_of` returns it as it is.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


def python_of(rule: Callable[..., Any]) -> Callable[..., Any]:
    """The pure Python form of a numba rule (the function itself when JIT is disabled)."""
    return getattr(rule, "py_func", rule)


__all__ = ["python_of"]
