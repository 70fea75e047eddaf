"""Libraries built in background threads, side by side, while Python goes on.

A run compiles several libraries (the closed-loop step, the diagnostics, a controller's own
code: the path integral's rollout kernel, iLQR's passes); built one after another, each waits
for the previous one although most of them do not depend on each other, and one of them keeps
only one CPU busy. :func:`compile_later` starts a build in a background thread and returns at
once with a :class:`~.compile.Compiling`, whose first use waits for it (``BufferedCall`` and
iLQR's bound passes accept one): the caller derives and generates the next function while the
compiler runs. Every compiler process of the process takes one of the CPUs' slots
(:func:`.units.compiler_slot`), so libraries started together share the CPUs, costliest unit
first, instead of oversubscribing them. Two requests of one new library share its build.
"""

from __future__ import annotations

import threading
from concurrent.futures import Future, ThreadPoolExecutor

import casadi as ca

from .compile import DEFAULT_FLAGS, Compiling, plan

BUILDERS = 8  # threads waiting on builds at once (the compiler slots bound the CPU use)
_lock = threading.Lock()
_pending: dict[str, Future] = {}  # library key -> its build under way
_executor: ThreadPoolExecutor | None = None


def compile_later(fn: ca.Function, flags=DEFAULT_FLAGS, *, verbose: bool = False) -> Compiling:
    """:func:`~.compile.compile_function` of ``fn``, its build started in a background thread:
    returns at once (a cached library is verified and loaded here and then) with a
    :class:`~.compile.Compiling` whose ``result()`` is the compiled function. Errors of the build
    are raised by ``result()``; bad arguments and the warnings are given here."""
    global _executor
    ready, key, job = plan(fn, flags, verbose, stacklevel=3)
    if job is None:
        done: Future = Future()
        done.set_result(ready)
        return Compiling(fn, done, key)
    with _lock:
        pending = _pending.get(key)
        if pending is None:
            if _executor is None:
                _executor = ThreadPoolExecutor(max_workers=BUILDERS, thread_name_prefix="nspi-build")
            pending = _pending[key] = _executor.submit(_run, key, job)
    return Compiling(fn, pending, key)


def _run(key: str, job) -> ca.Function:
    try:
        return job()
    finally:
        with _lock:
            _pending.pop(key, None)
