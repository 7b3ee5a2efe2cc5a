"""Compiled rules with a Python host: one function, called from compiled and Python code.

A timing rule that compiled code needs is a numba function (`@njit(inline="always")`), which
compiled callers inline. Python callers that run once per group or access take its pure Python
form, `python_of(rule)`, rather than paying numba's dispatch on every call: the same source,
so the rule is still written once. A rule that calls other rules gets their pure Python forms
too (its globals with each numba function replaced by its `python_of`), so no call inside it
pays the dispatch either. With ``NUMBA_DISABLE_JIT=1`` the rule is a plain function and
`python_of` returns it as it is.
"""

from __future__ import annotations

import types
from collections.abc import Callable
from typing import Any

_PYTHON_FORMS: dict[int, Callable[..., Any]] = {}


class _Scope(dict[str, Any]):
    """A rule's globals for its Python form: the rules it calls as Python forms, and every
    other name read from its module's globals when used (so later definitions, and changes to
    them, are seen)."""

    __slots__ = ("module",)

    def __init__(self, module: dict[str, Any], forms: dict[str, Any]) -> None:
        super().__init__(forms)
        self.module = module

    def __missing__(self, name: str) -> Any:
        return self.module[name]


def python_of(rule: Callable[..., Any]) -> Callable[..., Any]:
    """The pure Python form of a numba rule (the function itself when JIT is disabled)."""
    function = getattr(rule, "py_func", None)
    if function is None:
        return rule
    known = _PYTHON_FORMS.get(id(rule))
    if known is not None:
        return known
    names = function.__code__.co_names
    callees = {
        name: value for name in names if hasattr(value := function.__globals__.get(name), "py_func")
    }
    if not callees:
        _PYTHON_FORMS[id(rule)] = function
        return function
    scope = _Scope(function.__globals__, {"__builtins__": function.__globals__["__builtins__"]})
    form = types.FunctionType(
        function.__code__, scope, function.__name__, function.__defaults__, function.__closure__
    )
    form.__doc__, form.__qualname__ = function.__doc__, function.__qualname__
    _PYTHON_FORMS[id(rule)] = form  # before the callees: a rule that calls itself stops here
    for name, callee in callees.items():
        scope[name] = python_of(callee)
    return form


__all__ = ["python_of"]
