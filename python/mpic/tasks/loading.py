"""Loading a task: :func:`parse_task` (a dict) and :func:`load_task` (a YAML file, with dotted
overrides); every problem is reported at once as a :class:`~mpic.tasks.errors.ConfigError`."""
from __future__ import annotations

import difflib
import math
import os
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from mpic.tasks.errors import ConfigError, _fmt, _path, _Problems
from mpic.tasks.task import TaskConfig


def _all_fields(model=TaskConfig, seen=None) -> set:
    seen = set() if seen is None else seen
    out = set()
    for name, f in model.model_fields.items():
        out.add(name)
        ann = f.annotation
        for cand in (ann, *getattr(ann, "__args__", ())):
            if isinstance(cand, type) and issubclass(cand, BaseModel) and cand not in seen:
                seen.add(cand)
                out |= _all_fields(cand, seen)
    return out


def _message(e) -> list:
    """pydantic error dict -> list of (loc, message)."""
    t, loc, inp, ctx = e["type"], tuple(e["loc"]), e.get("input"), e.get("ctx") or {}
    err = ctx.get("error")
    if isinstance(err, _Problems):
        return [(loc + sub, m) for sub, m in err.items]
    if t == "missing":
        return [(loc, "required")]
    if t == "extra_forbidden":
        close = difflib.get_close_matches(str(loc[-1]), sorted(_all_fields()), 1)
        return [(loc, "unknown key" + (f" (did you mean {close[0]!r}?)" if close else ""))]
    if t in ("float_parsing", "float_type"):
        return [(loc, f"must be a number, got {_fmt(inp)}")]
    if t in ("int_parsing", "int_type", "int_from_float"):
        return [(loc, f"must be an integer, got {_fmt(inp)}")]
    if t in ("bool_parsing", "bool_type"):
        return [(loc, f"must be true or false, got {_fmt(inp)}")]
    if t == "string_type":
        return [(loc, f"must be a string, got {_fmt(inp)}")]
    if t == "list_type":
        return [(loc, f"must be a list, got {_fmt(inp)}")]
    if t in ("model_type", "model_attributes_type", "dict_type"):
        return [(loc, f"must be a mapping (key: value), got {_fmt(inp)}")]
    if t == "literal_error":
        return [(loc, f"must be one of {ctx.get('expected')}, got {_fmt(inp)}")]
    for key, op in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if key in ctx and t in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
            return [(loc, f"must be {op} {_fmt(ctx[key])}, got {_fmt(inp)}")]
    if t == "finite_number":
        return [(loc, f"must be finite, got {_fmt(inp)}")]
    msg = e["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    return [(loc, msg)]


def parse_task(data: Any, base_dir: str | os.PathLike | None = None, source: str = "task") -> TaskConfig:
    """Validate a task given as a dict (the parsed YAML); raises :class:`ConfigError`."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError([f"(top level): must be a mapping (key: value), got {_fmt(data)}"], source)
    nonfinite = _nonfinite_problems(data)
    try:
        cfg = TaskConfig.model_validate(data, context={"base_dir": None if base_dir is None
                                                       else str(base_dir)})
        if nonfinite:
            raise ConfigError(nonfinite, source)
    except ValidationError as ex:
        problems, seen = list(nonfinite), set(nonfinite)
        for e in ex.errors(include_url=False):
            for loc, m in _message(e):
                line = f"{_path(loc)}: {m}"
                if line not in seen:
                    seen.add(line)
                    problems.append(line)
        raise ConfigError(problems, source) from None
    cfg._base_dir = None if base_dir is None else str(base_dir)
    cfg._source = source
    return cfg


#: where .inf is a value of its own ("no bound", "no cap", "off"); NaN is never one
_INF_ALLOWED = ("limits", "tank.energy_max", "controller.max_force_jump",
                "controller.max_solve_time")


def _nonfinite_problems(data, path=()) -> list:
    """One "yaml.path: ..." line per NaN anywhere in the document, and per infinity outside
    the places where .inf means "no bound" (:data:`_INF_ALLOWED`)."""
    out = []
    if isinstance(data, dict):
        for k, v in data.items():
            out += _nonfinite_problems(v, path + (k,))
    elif isinstance(data, (list, tuple)):
        for i, v in enumerate(data):
            out += _nonfinite_problems(v, path + (i,))
    elif isinstance(data, float) and not math.isfinite(data):
        dotted = ".".join(str(p) for p in path if not isinstance(p, int))
        if math.isnan(data):
            out.append(f"{_path(path)}: must be a finite number, got nan")
        elif not any(dotted == a or dotted.startswith(a + ".") for a in _INF_ALLOWED):
            out.append(f"{_path(path)}: must be a finite number, got {_fmt(data)}")
    return out


def _set_dotted(d: dict, key: str, value) -> None:
    parts = key.split(".")
    for p in parts[:-1]:
        if not isinstance(d.get(p), dict):
            d[p] = {}
        d = d[p]
    d[parts[-1]] = value


def load_task(path: str | os.PathLike, overrides: dict | None = None) -> TaskConfig:
    """Read and validate a YAML task file.  ``overrides``: {"controller.type": "ic", ...}
    applied to the document before validation (command-line flags).  Raises
    :class:`ConfigError` (file missing, YAML syntax, or every schema problem at once)."""
    import yaml
    p = Path(path)
    if not p.is_file():
        raise ConfigError([f"no such file {str(p)!r}"], str(path))
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        raise ConfigError([f"YAML syntax error: {where}{getattr(e, 'problem', None) or e}"],
                          str(path)) from None
    if data is None:
        data = {}
    for k, v in (overrides or {}).items():
        if isinstance(data, dict):
            _set_dotted(data, k, v)
    return parse_task(data, base_dir=p.resolve().parent, source=str(path))
