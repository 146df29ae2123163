"""The sweep specification: ``--grid PATH=V1,V2,...``, ``--random PATH=DIST``, ``--seeds N|A-B``,
resolved into one validated task per run before any run starts.

PATH is a dotted path into the task file with optional list indexes, e.g.
``controller.horizon``, ``impedance.stiffness[0]``, ``limits.velocity_max[1]``,
``scene.friction``; ``A+B`` links paths (each value a list with one entry per path, e.g.
``limits.delta_u_min+limits.delta_u_max=[-0.1,0.1],[-0.2,0.2]``).  Values are YAML scalars or flow lists (``5``, ``0.1``, ``null``,
``[0.1, 0.1, 0.1]``).  Distributions: ``normal(mu,sigma)``, ``uniform(a,b)``,
``lognormal(mu,sigma)`` (of the log), ``randint(a,b)`` (a..b inclusive), ``choice(v1,v2,...)``.
A random parameter is drawn once per seed (the same draw at every grid point: common random
numbers), from a generator seeded by (seed, PATH).

Every resolved run is validated with :func:`mpic.tasks.parse_task`; a problem raises
:class:`SpecError` with one line naming the flag, the path and the reason.
"""
from __future__ import annotations

import copy
import hashlib
import itertools
import json
import re
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["SpecError", "RandomParam", "RunSpec", "parse_grid", "parse_random", "parse_seeds",
           "set_path", "resolve_runs", "load_document"]


class SpecError(ValueError):
    """A bad sweep flag or a resolved run that fails the task schema (one line)."""


_SEG = re.compile(r"([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def split_path(path: str) -> list:
    """``"impedance.stiffness[0]"`` -> ``["impedance", "stiffness", 0]``."""
    if not isinstance(path, str) or not path:
        raise SpecError(f"path {path!r}: empty")
    out = []
    for part in path.split("."):
        m = _SEG.match(part)
        if not m:
            raise SpecError(f"path {path!r}: bad segment {part!r} (expected name or name[index])")
        out.append(m.group(1))
        out += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return out


def _fmt_path(parts) -> str:
    s = ""
    for p in parts:
        s += f"[{p}]" if isinstance(p, int) else ("." if s else "") + p
    return s


def _lookup(obj, parts):
    """The validated config's value at parts (pydantic models / lists), or None."""
    for p in parts:
        if obj is None:
            return None
        if isinstance(p, int):
            obj = obj[p] if isinstance(obj, (list, tuple)) and p < len(obj) else None
        else:
            obj = getattr(obj, p, None) if not isinstance(obj, dict) else obj.get(p)
    if hasattr(obj, "model_dump"):
        return obj.model_dump(exclude_unset=True)
    return obj


def set_path(doc: dict, path: str, value, base_cfg=None) -> None:
    """Set ``value`` at ``path`` in the task document (a dict, changed in place).  A missing
    mapping is created; indexing a value that is not a list (missing, a scalar) starts from the
    validated task's value there (``base_cfg``, e.g. the default impedance or a limit given as
    one number), or from a list of nulls for an unset vector."""
    parts = split_path(path)
    node = doc
    for i, p in enumerate(parts):
        last = i == len(parts) - 1
        nxt = None if last else parts[i + 1]
        where = _fmt_path(parts[:i]) or "(top level)"
        if isinstance(p, int):
            if not isinstance(node, list):
                raise SpecError(f"{path}: {where} is not a list")
            if p >= len(node):
                raise SpecError(f"{path}: index {p} out of range ({where} has {len(node)} values)")
        elif not isinstance(node, dict):
            raise SpecError(f"{path}: {where} is {_kind(node)}, not a mapping")
        if last:
            node[p] = copy.deepcopy(value)
            return
        cur = node[p] if isinstance(p, int) or p in node else None
        if isinstance(nxt, int) and not isinstance(cur, list):
            base = _lookup(base_cfg, parts[:i + 1]) if base_cfg is not None else None
            if isinstance(base, (list, tuple)):
                cur = [copy.deepcopy(x) for x in base]
            elif base is None and cur is None:
                cur = [None] * (3 if nxt < 3 else 6)     # an unset vector: nulls (= no bound)
            else:
                raise SpecError(f"{path}: {_fmt_path(parts[:i + 1])} is {_kind(cur if cur is not None else base)}, "
                                f"not a list")
            node[p] = cur
        elif isinstance(nxt, str) and not isinstance(cur, dict):
            if cur is not None:
                hint = _fmt_path(parts[:i] + parts[-1:])
                raise SpecError(f"{path}: {_fmt_path(parts[:i + 1])} is {_kind(cur)}, not a mapping "
                                f"(did you mean {hint}?)")
            cur = {}
            node[p] = cur
        node = cur


def _kind(v) -> str:
    if isinstance(v, bool):
        return f"a bool ({str(v).lower()})"
    if isinstance(v, (int, float)):
        return f"a number ({v:g})"
    if isinstance(v, str):
        return f"a string ({v!r})"
    if isinstance(v, list):
        return "a list"
    return "null" if v is None else type(v).__name__


# ------------------------------------------------------------------ flag parsing
def _split_top(text: str) -> list:
    """Split on commas outside brackets / parentheses."""
    out, depth, cur = [], 0, ""
    for ch in text:
        if ch in "[(":
            depth += 1
        elif ch in "])":
            depth -= 1
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    out.append(cur)
    return [s.strip() for s in out]


def _value(text: str, flag: str):
    import yaml
    try:
        return yaml.safe_load(text) if text != "" else None
    except yaml.YAMLError:
        raise SpecError(f"{flag}: value {text!r} is not a YAML scalar or list") from None


def _flag_kv(spec: str, flag: str):
    path, sep, rest = spec.partition("=")
    if not sep or not path.strip():
        raise SpecError(f"{flag} {spec!r}: expected PATH=VALUES")
    path = path.strip()
    for p in path.split("+"):
        split_path(p)
    return path, rest.strip()


def parse_grid(specs) -> dict:
    """``["controller.horizon=5,10", ...]`` (or a dict {path: [values]}) -> {path: [values]}."""
    if isinstance(specs, dict):
        out = {}
        for k, v in specs.items():
            for p in k.split("+"):
                split_path(p)
            vals = list(v) if isinstance(v, (list, tuple)) else [v]
            if not vals:
                raise SpecError(f"--grid {k}: no values")
            out[k] = vals
        return out
    out = {}
    for s in specs or ():
        path, rest = _flag_kv(s, "--grid")
        if path in out:
            raise SpecError(f"--grid {path}: given twice")
        vals = [_value(x, f"--grid {path}") for x in _split_top(rest)]
        if not rest or not vals:
            raise SpecError(f"--grid {path}: no values")
        out[path] = vals
    return out


_DISTS = {"normal": 2, "uniform": 2, "lognormal": 2, "randint": 2, "choice": None}


@dataclass(frozen=True)
class RandomParam:
    """One ``--random PATH=DIST(args)``."""
    path: str
    dist: str
    args: tuple

    def draw(self, seed: int):
        rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, zlib.crc32(self.path.encode())])
        a = self.args
        if self.dist == "normal":
            return float(rng.normal(a[0], a[1]))
        if self.dist == "uniform":
            return float(rng.uniform(a[0], a[1]))
        if self.dist == "lognormal":
            return float(rng.lognormal(a[0], a[1]))
        if self.dist == "randint":
            return int(rng.integers(int(a[0]), int(a[1]) + 1))
        return copy.deepcopy(a[int(rng.integers(len(a)))])

    def text(self) -> str:
        return f"{self.dist}({','.join(json.dumps(x) for x in self.args)})"


def parse_random(specs) -> list:
    """``["scene.friction=uniform(0.05,0.2)"]`` (or a dict {path: "uniform(0.05,0.2)"})."""
    items = list(specs.items()) if isinstance(specs, dict) else None
    out, seen = [], set()
    for s in (items if items is not None else (specs or ())):
        if items is not None:
            path, rest = s[0], str(s[1])
            split_path(path)
        else:
            path, rest = _flag_kv(s, "--random")
        flag = f"--random {path}"
        m = re.fullmatch(r"([a-z]+)\((.*)\)", rest)
        if not m or m.group(1) not in _DISTS:
            raise SpecError(f"{flag}={rest}: expected one of normal(mu,sigma), uniform(a,b), "
                            "lognormal(mu,sigma), randint(a,b), choice(v1,...)")
        dist = m.group(1)
        args = tuple(_value(x, flag) for x in _split_top(m.group(2)))
        n = _DISTS[dist]
        if n is not None:
            if len(args) != n or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in args):
                raise SpecError(f"{flag}={rest}: {dist} takes {n} numbers")
            if dist in ("normal", "lognormal") and not args[1] >= 0:
                raise SpecError(f"{flag}={rest}: sigma must be >= 0")
            if dist in ("uniform", "randint") and not args[1] >= args[0]:
                raise SpecError(f"{flag}={rest}: needs a <= b")
        elif not args:
            raise SpecError(f"{flag}={rest}: choice needs values")
        if path in seen:
            raise SpecError(f"{flag}: given twice")
        seen.add(path)
        out.append(RandomParam(path, dist, args))
    return out


def parse_seeds(spec) -> list:
    """``N`` -> 0..N-1, ``A-B`` -> A..B, a list / range -> itself; None -> [None] (the task's seed)."""
    if spec is None:
        return [None]
    if isinstance(spec, (list, tuple, range)):
        seeds = list(spec)
    elif isinstance(spec, int) and not isinstance(spec, bool):
        seeds = list(range(spec))
    else:
        s = str(spec).strip()
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", s)
        if not m:
            raise SpecError(f"--seeds {spec!r}: expected N or A-B")
        seeds = list(range(int(m.group(1)))) if m.group(2) is None else \
            list(range(int(m.group(1)), int(m.group(2)) + 1))
    if not seeds or any(isinstance(x, bool) or not isinstance(x, (int, np.integer)) for x in seeds):
        raise SpecError(f"--seeds {spec!r}: expected N >= 1 or A-B with A <= B")
    return [int(x) for x in seeds]


# ------------------------------------------------------------------ resolution
@dataclass
class RunSpec:
    """One run: the overrides (grid + random), the seed, the resolved document and its key."""
    index: int
    overrides: dict
    seed: int
    document: dict = field(repr=False)
    key: str = ""


def load_document(task_path) -> tuple:
    """(raw YAML dict, validated TaskConfig) of a task file; ConfigError -> SpecError."""
    import yaml

    from mpic.tasks import ConfigError, load_task
    p = Path(task_path)
    try:
        cfg = load_task(p)
    except ConfigError as e:
        raise SpecError(f"{task_path}: " + "; ".join(e.problems)) from None
    return (yaml.safe_load(p.read_text()) or {}), cfg


def run_key(cfg, extra: dict | None = None) -> str:
    """Hash of the resolved (validated, defaults filled) task and the options that change a row."""
    doc = {"task": cfg.model_dump(mode="json"), "base_dir": cfg._base_dir, **(extra or {})}
    text = json.dumps(doc, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def resolve_runs(task_path, grid: dict, random: list, seeds: list, extra_key: dict | None = None) -> list:
    """Every run of the sweep, validated: list of :class:`RunSpec`.  Raises SpecError naming the
    first bad flag (its path, value and the schema's reason)."""
    from mpic.tasks import ConfigError, parse_task
    raw, base = load_document(task_path)
    base_dir = Path(task_path).resolve().parent
    paths = list(grid)
    combos = list(itertools.product(*(grid[p] for p in paths))) if paths else [()]
    runs, cache = [], {}
    for combo in combos:
        for seed in seeds:
            ov = dict(zip(paths, combo))
            for r in random:
                ov[r.path] = r.draw(0 if seed is None else seed)
            doc = copy.deepcopy(raw)
            for path, val in ov.items():
                flag = "--grid" if path in grid else "--random"
                try:
                    for p, v in _linked(path, val):
                        set_path(doc, p, v, base)
                except SpecError as e:
                    raise SpecError(f"{flag} {path}={json.dumps(val)}: {e}") from None
            if seed is not None:
                doc["seed"] = int(seed)
            ck = json.dumps(doc, sort_keys=True, default=str)
            if ck not in cache:
                try:
                    cache[ck] = parse_task(doc, base_dir=base_dir, source=str(task_path))
                except ConfigError as e:
                    raise SpecError(_explain(e.problems, ov, grid)) from None
            cfg = cache[ck]
            s = cfg.seed
            runs.append(RunSpec(len(runs), ov, int(s), doc, run_key(cfg, extra_key)))
    return runs


def _linked(path: str, val) -> list:
    """``A+B`` = linked paths: each value is a list with one entry per path (e.g. a symmetric
    box: ``limits.delta_u_min+limits.delta_u_max=[-0.1,0.1],[-0.2,0.2]``)."""
    parts = path.split("+")
    if len(parts) == 1:
        return [(path, val)]
    if not isinstance(val, list) or len(val) != len(parts):
        raise SpecError(f"linked paths take a list of {len(parts)} values per grid point")
    return list(zip(parts, val))


def _explain(problems, ov, grid) -> str:
    """One line: the flag whose path the first problem names, else the overrides."""
    first = problems[0]
    head = first.split(":", 1)[0]
    for path, val in ov.items():
        norms = [_fmt_path(split_path(p)) for p in path.split("+")]
        if any(head == n or head.startswith(n + ".") or head.startswith(n + "[")
               or n.startswith(head + ".") or n.startswith(head + "[") for n in norms):
            flag = "--grid" if path in grid else "--random"
            return f"{flag} {path}={json.dumps(val)}: {'; '.join(problems)}"
    return f"overrides {json.dumps(ov)}: {'; '.join(problems)}"
