"""The value types of a task file: the strict base model, vectors (3 or 6 values, a scalar, null =
unbounded), impedance matrices."""
from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict

from mpic.tasks.errors import _fmt


class _Base(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_default=True)


# ------------------------------------------------------------------------- vectors
def _vector(v, name_hint=None, sizes=(3, 6)):
    """Scalar -> [v, v, v]; list kept; None kept. Entries None -> inf (caller decides sign)."""
    if v is None:
        return None
    if isinstance(v, bool):
        raise ValueError(f"must be a number or a list of {' or '.join(map(str, sizes))} numbers, "
                         f"got {_fmt(v)}")
    if isinstance(v, (int, float)):
        return [float(v)] * 3
    if not isinstance(v, (list, tuple)):
        raise ValueError(f"must be a number or a list of {' or '.join(map(str, sizes))} numbers, "
                         f"got {_fmt(v)}")
    if len(v) not in sizes:
        raise ValueError(f"must have {' or '.join(map(str, sizes))} values, got {len(v)}")
    return list(v)


def _numbers(v, path=()):
    """Check that every entry is a finite number or None/inf; returns problems."""
    out = []
    for i, x in enumerate(v):
        if x is None:
            continue
        if isinstance(x, bool) or not isinstance(x, (int, float)):
            out.append((path + (i,), f"must be a number or null, got {_fmt(x)}"))
        elif math.isnan(x):
            out.append((path + (i,), "must not be NaN"))
    return out


def _six(v, fill) -> np.ndarray:
    """3 or 6 entries (None = fill) -> (6,) array, rotational axes = fill when 3 given."""
    a = np.full(6, fill, float)
    for i, x in enumerate(v):
        a[i] = fill if x is None else float(x)
    return a


def _matrix_or_vector(name, v, positive=True):
    """6 values or a 6x6 SPD matrix; returns (value as ndarray, problems)."""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        v = [v] * 6
    if not isinstance(v, (list, tuple)):
        return None, [((), f"must be 6 values or a 6x6 matrix, got {_fmt(v)}")]
    if len(v) == 6 and all(isinstance(r, (list, tuple)) for r in v):
        probs = []
        for i, r in enumerate(v):
            if len(r) != 6:
                probs.append(((i,), f"matrix row must have 6 values, got {len(r)}"))
                continue
            for j, x in enumerate(r):
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                    probs.append(((i, j), f"must be a finite number, got {_fmt(x)}"))
        if probs:
            return None, probs
        a = np.array(v, float)
        if np.abs(a - a.T).max() > 1e-9 * max(1.0, np.abs(a).max()):
            return None, [((), "matrix must be symmetric")]
        if np.linalg.eigvalsh(a).min() <= 0:
            return None, [((), f"matrix must be positive definite (smallest eigenvalue "
                               f"{np.linalg.eigvalsh(a).min():g})")]
        return a, []
    if len(v) != 6:
        return None, [((), f"must be 6 values (x y z rx ry rz) or a 6x6 matrix, got {len(v)} values")]
    probs = []
    for i, x in enumerate(v):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            probs.append(((i,), f"must be a finite number, got {_fmt(x)}"))
        elif positive and not x > 0:
            probs.append(((i,), f"must be > 0, got {_fmt(x)}"))
    return (None if probs else np.array(v, float)), probs


# ------------------------------------------------------------------------- sections
