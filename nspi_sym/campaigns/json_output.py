"""JSON as the campaign files store it: NumPy scalars become Python numbers, non-finite floats
``null``, and fields keep their documented order."""

from __future__ import annotations

import json
import math

import numpy as np


def clean_json(obj):
    """``obj`` with NumPy scalars made Python numbers and non-finite floats made ``None``."""
    if isinstance(obj, dict):
        return {str(k): clean_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean_json(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return clean_json(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj


def dumps(obj) -> str:
    """JSON text of a summary: sorted keys are not used, so fields keep their documented order."""
    return json.dumps(clean_json(obj), indent=2, ensure_ascii=False, allow_nan=False) + "\n"
