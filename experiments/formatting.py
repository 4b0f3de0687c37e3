"""Plain forms of experiment results: JSON-ready data and numbers for tables and titles."""

import math

import numpy as np


def jsonable(value, *, drop_private: bool = False):
    """``value`` with numpy arrays and scalars made Python ones and non-finite floats None.

    drop_private leaves out dict keys that start with "_" (in-memory extras).
    """
    if isinstance(value, dict):
        return {
            str(k): jsonable(v, drop_private=drop_private)
            for k, v in value.items()
            if not (drop_private and str(k).startswith("_"))
        }
    if isinstance(value, list | tuple):
        return [jsonable(v, drop_private=drop_private) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist(), drop_private=drop_private)
    if isinstance(value, float | np.floating):
        return None if not math.isfinite(value) else float(value)
    if isinstance(value, np.integer | np.bool_):
        return value.item()
    return value


def num(value, nd: int = 3) -> str:
    """``value`` with ``nd`` decimals, or "n/a" when it is missing or not finite."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:.{nd}f}"
