"""Code generation: SX functions compiled to C, cached on disk and evaluated with zero copies.

* :mod:`.compile`: CasADi C code generation, the compiler call, the on-disk cache keyed by the
  function, flags and toolchain, and the zero-copy evaluators (:class:`~.compile.BufferedCall`,
  :class:`~.compile.BatchEvaluator`).
* :mod:`.cache`: the cache's integrity: a checksum file per library, verified before every
  load; damaged libraries rebuilt; one builder per entry at a time.
* :mod:`.units`: large generated C cut into translation units; every compiler process of the
  Python process takes one of a CPU's worth of slots, so libraries built side by side
  (:mod:`.background`) share the CPUs.
* :mod:`.background`: :func:`~.background.compile_later`, a library built in a background
  thread while Python goes on.
* :mod:`.derived`: libraries found by what their function is derived from (a recipe), before
  deriving it (iLQR's passes).
* :mod:`.lanes`: the lane-parallel C emitter of the path integral's rollouts (one SIMD lane
  per sample); :mod:`.philox`: the counter-based noise its kernels can draw themselves.
* :mod:`.export`: a whole controller as a self-contained C project (``nspi_sym.deploy``). It
  generates code from hierarchies and controllers, so it is the exception to the rule below:
  it sits above the controllers (its own layer in ``tests/test_layout.py``) and nothing in
  this package imports it.

Imports only :mod:`nspi_sym.errors`: the core (:mod:`nspi_sym.simulate`) and the controllers
build on it, so it knows nothing of tasks, hierarchies or controllers.
"""

from .compile import BatchEvaluator, BufferedCall, compile_function

__all__ = ["BatchEvaluator", "BufferedCall", "compile_function"]
