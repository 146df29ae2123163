"""Errors of a task file: :class:`ConfigError` (all problems at once, each with its YAML path)
and the formatting of pydantic's errors into such messages."""
from __future__ import annotations

import math




class ConfigError(ValueError):
    """Invalid task file: ``problems`` = list of "yaml.path: message" strings."""

    def __init__(self, problems, source: str = "task"):
        self.problems = list(problems)
        self.source = source
        n = len(self.problems)
        super().__init__(f"{source}: {n} problem{'s' * (n != 1)}:\n  " + "\n  ".join(self.problems))


class _Problems(ValueError):
    """Several problems found by one validator: list of (sub-path tuple, message)."""

    def __init__(self, items):
        self.items = list(items)
        super().__init__("; ".join(m for _, m in self.items))


def _fmt(v) -> str:
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return f"{v:g}"
    if isinstance(v, str):
        return repr(v)
    return repr(v) if not isinstance(v, (int, bool)) else str(v)


def _path(loc) -> str:
    s = ""
    for x in loc:
        if isinstance(x, int):
            s += f"[{x}]"
        else:
            s += ("." if s else "") + str(x)
    return s or "(top level)"
