"""Smoothing of a sampling controller's applied input sequence (path integral, MPPI).

Sampled controllers apply one noisy estimate per step, so their inputs jitter. The usual
remedies of MPPI implementations, applied here to the *level's own input* v_k before the
hierarchy projects it (u = … + N_k u_k(v_k)), so strict priority is untouched:

* ``kind="savgol"`` (Nav2's MPPI controller): a Savitzky–Golay filter, a least-squares
  polynomial of degree ``order`` over a sliding ``window``, run over the last window − 1
  applied inputs followed by the new sequence (the updated nominal ū_0..ū_{H−1} with
  importance sampling, else the one new estimate). The new inputs are replaced by the
  filtered values (``scipy.signal.savgol_filter``, ``mode="interp"``: the last window is fitted
  by one polynomial, so the newest value is a causal fit).
* ``kind="lowpass"``: a first-order low-pass y_t = β y_{t−1} + (1 − β) s_t over the same
  sequence, started from the last applied input (β = ``beta`` ∈ [0, 1)).

The filtered nominal is what the next step warm-starts from (as Nav2 does).
"""

from __future__ import annotations

from collections import deque

import numpy as np
from scipy.signal import savgol_filter

from .. import checks

KINDS = ("savgol", "lowpass")


class Smoothing:
    """How to smooth the applied sequence (see the module docstring)."""

    def __init__(self, kind: str = "savgol", window: int = 9, order: int = 2, beta: float = 0.8):
        who = "smoothing "
        self.kind = checks.choice(kind, "kind", KINDS, owner=who)
        self.window = checks.integer(window, "window", 3, odd=True, owner=who, hint=" (steps)")
        self.order = checks.in_range(order, "order", 0, self.window, integer=True, upper_name="window", owner=who)
        self.beta = checks.in_range(beta, "beta", 0, 1, owner=who)

    def __repr__(self) -> str:
        if self.kind == "savgol":
            return f"Smoothing('savgol', window={self.window}, order={self.order})"
        return f"Smoothing('lowpass', beta={self.beta})"

    def start(self) -> SmoothingState:
        return SmoothingState(self)


class SmoothingState:
    """The applied inputs a :class:`Smoothing` remembers during one run."""

    def __init__(self, smoothing: Smoothing):
        self.smoothing = smoothing
        self.history: deque = deque(maxlen=smoothing.window - 1)

    def smooth(self, sequence: np.ndarray) -> np.ndarray:
        """The new input sequence (n × n_u, first row applied now) after filtering with the history."""
        seq = np.atleast_2d(np.asarray(sequence, dtype=float))
        sm = self.smoothing
        if not self.history:
            return seq.copy()
        past = np.array(self.history)
        if sm.kind == "lowpass":
            out = np.empty_like(seq)
            prev = past[-1]
            for t in range(len(seq)):
                prev = sm.beta * prev + (1 - sm.beta) * seq[t]
                out[t] = prev
            return out
        full = np.vstack([past, seq])
        if len(full) < sm.window:
            full = np.vstack([np.repeat(full[:1], sm.window - len(full), axis=0), full])
        filtered = savgol_filter(full, sm.window, sm.order, axis=0, mode="interp")
        return filtered[-len(seq) :]

    def applied(self, u: np.ndarray) -> None:
        """Remember the input applied this step."""
        self.history.append(np.array(u, dtype=float))
