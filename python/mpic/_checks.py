"""Argument checks shared by the layers (numpy only): one message style for a bad number."""
from __future__ import annotations

import numpy as np

__all__ = ["check_number"]


def check_number(name, value, lo=None, lo_open=False, unit="", allow_inf=False):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}={value!r}: expected a number") from None
    u = f" [{unit}]" if unit else ""
    if np.isnan(v) or (np.isinf(v) and not allow_inf):
        raise ValueError(f"{name}={value!r}: must be finite{u}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise ValueError(f"{name}={value!r}: must be {'>' if lo_open else '>='} {lo:g}{u}")
    return v
