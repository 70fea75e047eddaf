"""Compiled, cached, zero-copy evaluation of CasADi functions.

:func:`compile_function` generates C for a ``casadi.Function``, compiles it with optimisation
flags and loads it with ``casadi.external``. Libraries are cached on disk (``$NSPI_SYM_CACHE``,
default ``~/.cache/nspi_sym``) under a hash of the function's serialisation, the flags (and, for
functions large enough to be compiled in pieces, the sizes of the pieces: :mod:`.units`), the
compiler (path and version), the CPU's instruction-set flags (code is built with
``-march=native``) and the CasADi version, so a second run compiles nothing. A library is written to
a temporary name and renamed into place, with a checksum file written last; it is loaded only
after its size and SHA-256 match that file, and a damaged one is rebuilt after one warning
(:mod:`.cache`), so no process loads a half-written or corrupted library. A function with a
recipe (:func:`.derived.attach_recipe`) is looked up by its record first, unserialised. Without a C compiler the function is returned as is (CasADi's own
evaluation) after one warning. :func:`.background.compile_later` starts the same build in a background
thread and returns at once, so the libraries a run needs (closed-loop step, diagnostics, a
controller's own code) compile side by side while Python derives the next one; their
compiler processes share the CPUs through :func:`.units.compiler_slot`.

:class:`BufferedCall` evaluates a function on NumPy arrays with no copies through
``Function.buffer()``; :class:`BatchEvaluator` evaluates it over N samples in chunks, one
thread per chunk group (the compiled code releases the GIL).

Memory layout: CasADi is column-major, so the samples of a mapped input of size n_in form an
(n_in × N) matrix whose memory is the C-ordered NumPy array of shape (N, n_in).
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import os
import platform
import shutil
import subprocess
import tempfile
import threading
import warnings
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import CompileError, ConfigError
from . import cache, units

DEFAULT_FLAGS = ("-O3", "-march=native", "-fno-math-errno", "-fno-trapping-math")
# GCC's -O3 time grows faster than linearly with the size of the code (iLQR's backward pass on
# panda-reach is 9 MB of C). Generated C above LARGE_SOURCE_BYTES is built with -O1, which
# compiles such code several times faster; its largest functions are cut into pieces (units.py).
LARGE_SOURCE_BYTES = 4_000_000
LARGE_SOURCE_FLAGS = ("-O1", "-march=native", "-fno-math-errno", "-fno-trapping-math")
AUTO_CHUNK_MIN = 1024  # samples per chunk chosen by BatchEvaluator(chunk=None): at least ...
AUTO_CHUNK_MAX = 8192  # ... and at most
_warned_no_compiler = False
_lock = threading.Lock()
_loaded: dict[str, ca.Function] = {}
RECIPE_ATTRIBUTE = "nspi_sym_recipe"  # a function's recipe lookup: .derived.attach_recipe
_private_cache: dict[str, Path] = {}  # unwritable cache directory -> this process's temporary stand-in
_private_lock = threading.Lock()


def _writable(path: Path) -> None:
    """Raise OSError unless a file can be created in the directory ``path`` (tried, then removed)."""
    fd, probe = tempfile.mkstemp(prefix=".nspi-write-test-", dir=path)
    os.close(fd)
    os.unlink(probe)


def cache_dir() -> Path:
    """Directory of compiled libraries: ``$NSPI_SYM_CACHE`` or ``~/.cache/nspi_sym``.

    A directory that cannot be written (a read-only mount, no permission) is replaced, for this
    process, by a private temporary one (removed at exit) with one warning naming
    ``NSPI_SYM_CACHE``: the run works, compiling what it needs again. A file in the way raises
    the OSError.
    """
    root = os.environ.get("NSPI_SYM_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "nspi_sym")
    path = Path(root)
    if root in _private_cache:
        return _private_cache[root]
    try:
        path.mkdir(parents=True, exist_ok=True)
        _writable(path)
        return path
    except (FileExistsError, NotADirectoryError):
        raise  # a file in the way: not a place for a cache at all (simulate names NSPI_SYM_CACHE)
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
    with _private_lock:
        if root not in _private_cache:
            import atexit

            private = Path(tempfile.mkdtemp(prefix="nspi_sym-cache-"))
            atexit.register(shutil.rmtree, private, True)
            _private_cache[root] = private
            warnings.warn(
                f"nspi_sym: the compile cache {root} is not writable ({why}); this process compiles into a private "
                f"temporary cache {private} instead, removed at exit; point NSPI_SYM_CACHE at a writable directory "
                f"to keep compiled functions between runs",
                RuntimeWarning,
                stacklevel=2,
            )
    return _private_cache[root]


def find_compiler() -> str | None:
    """The C compiler to use: ``$CC`` if set, else cc, gcc or clang on PATH; None if there is none."""
    cc = os.environ.get("CC")
    if cc:
        return shutil.which(cc)
    for cand in ("cc", "gcc", "clang"):
        found = shutil.which(cand)
        if found:
            return found
    return None


@functools.cache
def toolchain_identity(compiler: str | None) -> str:
    """What a compiled library depends on besides its source: the compiler's path and version
    and, because code is built with ``-march=native``, the CPU's instruction-set flags (a cache
    shared between machines must not hand one CPU another's binary)."""
    version = ""
    if compiler:
        try:
            proc = subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=30)
            version = proc.stdout.splitlines()[0] if proc.stdout else ""
        except (OSError, subprocess.SubprocessError):
            version = "unknown"
    cpu = platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "Features")):
                cpu += " " + line.split(":", 1)[1].strip()
                break
    except OSError:
        cpu += " " + platform.processor()
    return f"{compiler}|{version}|{cpu}"


def function_key(fn: ca.Function, flags) -> str:
    """Hash identifying the compiled library of ``fn`` built with ``flags``."""
    h = hashlib.sha256()
    h.update(fn.serialize().encode())
    h.update(repr(tuple(flags)).encode())
    if tuple(flags) == DEFAULT_FLAGS:  # the size rule decides the flags actually used
        h.update(repr((LARGE_SOURCE_BYTES, LARGE_SOURCE_FLAGS)).encode())
    if largest_sx_function(fn) > units.SPLIT_STATEMENTS:  # it may be built in pieces (units.py)
        h.update(repr(("units", units.SPLIT_STATEMENTS, units.PIECE_STATEMENTS, units.UNIT_STATEMENTS)).encode())
    h.update(ca.__version__.encode())
    h.update(toolchain_identity(find_compiler()).encode())
    return h.hexdigest()[:24]


def largest_sx_function(fn: ca.Function) -> int:
    """Instructions of the largest SX function in ``fn`` (itself or any it calls); 0 if none.
    CasADi writes at most one C statement per instruction."""
    return max((g.n_instructions() for g in [fn, *fn.find_functions()] if g.is_a("SXFunction")), default=0)


def compile_function(fn: ca.Function, flags=DEFAULT_FLAGS, *, verbose: bool = False) -> ca.Function:
    """Compiled equivalent of ``fn`` (same inputs and outputs), built once and cached on disk."""
    ready, _, job = plan(fn, flags, verbose, stacklevel=3)
    return ready if job is None else job()


class Compiling:
    """A function being compiled in the background (:func:`.background.compile_later`): ``symbolic``, the
    CasADi function (the compiled one has its inputs, outputs and name), ``key``, its library's
    cache key (None when it is not compiled: no compiler, ``NSPI_SYM_NO_COMPILE``), and
    :meth:`result`, the compiled function, once built (waits for it; raises what the build
    raised)."""

    def __init__(self, symbolic: ca.Function, future: Future, key: str | None = None):
        self.symbolic = symbolic
        self.key = key
        self._future = future

    def done(self) -> bool:
        return self._future.done()

    def result(self) -> ca.Function:
        return self._future.result()

    def add_done_callback(self, fn) -> None:
        """``fn(future)`` once the build is over (at once if it is), as ``Future.add_done_callback``."""
        self._future.add_done_callback(fn)


def load_cached(key: str, name: str) -> ca.Function | None:
    """The function ``name`` of the cached library of ``key`` (:func:`function_key`), loaded if
    the library is there and verified (:func:`.cache.check`); None otherwise."""
    with _lock:
        if key in _loaded:
            return _loaded[key]
    lib = cache_dir() / f"nspi_{key}.so"
    if cache.check(lib) is not None:
        return None
    loaded = ca.external(name, str(lib))
    with _lock:
        _loaded[key] = loaded
    return loaded


def plan(fn: ca.Function, flags, verbose: bool = False, stacklevel: int = 2):
    """(function, key, None) when ``fn`` needs no build here (loaded before, cached on disk and
    verified, no compiler, or compiling disabled; key None when not compiled), else (None, key,
    job): ``job()`` builds, publishes and loads the library. Checks and warnings happen here."""
    global _warned_no_compiler
    if not isinstance(fn, ca.Function):
        raise ConfigError(f"compile_function needs a casadi.Function, got {type(fn).__name__}")
    if os.environ.get("NSPI_SYM_NO_COMPILE") == "1":
        return fn, None, None
    compiler = find_compiler()
    if compiler is None:
        if not _warned_no_compiler:
            warnings.warn(
                "nspi_sym: no C compiler found (set CC or install gcc); falling back to CasADi's "
                "interpreted evaluation, which is several times slower",
                RuntimeWarning,
                stacklevel=stacklevel,
            )
            _warned_no_compiler = True
        return fn, None, None
    lookup = getattr(fn, RECIPE_ATTRIBUTE, None)  # follow(fn, flags), remember(fn, flags, key)
    if lookup is not None and (found := lookup.follow(fn, flags)) is not None:  # fn not serialised
        return found[0], found[1], None
    remember = (lambda key: None) if lookup is None else (lambda key: lookup.remember(fn, flags, key))
    key = function_key(fn, flags)
    with _lock:
        if key in _loaded:
            remember(key)
            return _loaded[key], key, None
    cname = f"nspi_{key}"
    directory = cache_dir()
    lib = directory / f"{cname}.so"
    found = load_cached(key, fn.name())
    if found is not None:
        remember(key)
        return found, key, None

    def job() -> ca.Function:
        if not cache.ensure(lib, lambda: _build(fn, cname, lib, compiler, flags, verbose)):
            raise CompileError(
                f"the cached library {lib} could not be verified after rebuilding it; delete {directory}"
            )
        loaded = ca.external(fn.name(), str(lib))
        with _lock:
            _loaded[key] = loaded
        remember(key)  # after the library is published and verified
        return loaded

    return None, key, job


def _build(fn: ca.Function, cname: str, lib: Path, compiler: str, flags, verbose: bool) -> bool:
    directory = lib.parent
    with tempfile.TemporaryDirectory(dir=directory, prefix=".build-") as tmp:
        gen = ca.CodeGenerator(f"{cname}.c", {"with_header": False, "casadi_real": "double"})
        gen.add(fn)
        gen.generate(tmp + os.sep)
        src = Path(tmp) / f"{cname}.c"
        out = Path(tmp) / f"{cname}.so"
        units.build_library(src, out, compiler, build_flags(flags, src.stat().st_size), fn.name())
        if verbose:
            print(f"compiled {fn.name()} -> {lib}")
        cache.publish(out, lib)  # atomic: readers see the old file, the new one, never half of one
    return True


def build_flags(flags, source_bytes: int) -> tuple[str, ...]:
    """The flags a library of ``source_bytes`` of C is built with: ``LARGE_SOURCE_FLAGS`` in place
    of the default ones above ``LARGE_SOURCE_BYTES``, otherwise ``flags`` as given."""
    if tuple(flags) == DEFAULT_FLAGS and source_bytes > LARGE_SOURCE_BYTES:
        return LARGE_SOURCE_FLAGS
    return tuple(flags)


class BufferedCall:
    """Zero-copy evaluation of ``fn`` on float64 NumPy arrays through ``Function.buffer()``.

    Each thread gets its own buffer. Inputs must be contiguous float64 arrays holding
    ``fn.nnz_in(i)`` numbers (in CasADi's column-major order); outputs are written into arrays
    given by the caller or allocated once per thread and reused (copy them to keep them).
    ``fn`` may be a :class:`Compiling` (:func:`.background.compile_later`): the first call waits for it.
    """

    def __init__(self, fn: ca.Function | Compiling):
        self._compiling = fn if isinstance(fn, Compiling) else None
        self._fn = None if self._compiling is not None else fn
        fn = self._compiling.symbolic if self._compiling is not None else fn
        self._name = fn.name()
        self._local = threading.local()
        self.n_in = fn.n_in()
        self.n_out = fn.n_out()
        self.in_sizes = [fn.nnz_in(i) for i in range(self.n_in)]
        self.out_sizes = [fn.nnz_out(i) for i in range(self.n_out)]
        self._in_names = fn.name_in()
        for i in range(self.n_in):
            if fn.nnz_in(i) != fn.numel_in(i):
                raise ConfigError(f"{fn.name()}: input {i} is sparse; BufferedCall needs dense inputs")

    @property
    def fn(self) -> ca.Function:
        """The function evaluated (a :class:`Compiling` one once built: waits for it)."""
        if self._fn is None:
            self._fn = self._compiling.result()
        return self._fn

    def _state(self):
        st = getattr(self._local, "state", None)
        if st is None:
            buf, trigger = self.fn.buffer()
            outs = [np.zeros(n) for n in self.out_sizes]
            for i, arr in enumerate(outs):
                buf.set_res(i, memoryview(arr))
            st = self._local.state = (buf, trigger, outs)
        return st

    def __call__(self, *args, out=None) -> list[np.ndarray]:
        if len(args) != self.n_in:
            raise ConfigError(f"{self._name} takes {self.n_in} inputs {self._in_names}, got {len(args)}")
        buf, trigger, outs = self._state()
        keep = []
        for i, a in enumerate(args):
            arr = _flat(a, self.in_sizes[i], self.fn, i)
            keep.append(arr)
            buf.set_arg(i, memoryview(arr))
        if out is not None:
            for i, arr in enumerate(out):
                if arr.dtype != np.float64 or not arr.flags.c_contiguous or arr.size != self.out_sizes[i]:
                    raise ConfigError(
                        f"{self._name}: out[{i}] must be a contiguous float64 array of {self.out_sizes[i]}"
                    )
                buf.set_res(i, memoryview(arr.reshape(-1)))
            trigger()
            for i, arr in enumerate(outs):
                buf.set_res(i, memoryview(arr))
            return list(out)
        trigger()
        return outs


def _flat(a, size: int, fn: ca.Function, i: int) -> np.ndarray:
    arr = (
        a
        if isinstance(a, np.ndarray) and a.dtype == np.float64 and a.flags.c_contiguous
        else np.ascontiguousarray(a, dtype=np.float64)
    )
    arr = arr.reshape(-1)
    if arr.size != size:
        raise ConfigError(
            f"{fn.name()}: input {i} ({fn.name_in(i)}) needs {size} numbers, got an array of shape {np.shape(a)}"
        )
    return arr


class BatchEvaluator:
    """Evaluate a single-sample function over N samples at once, threads over sample chunks.

    The function is mapped over a fixed ``chunk`` of samples and that map is compiled (a
    compiled map costs ~15 ns per sample of overhead; mapping an already compiled function in
    CasADi's interpreter costs ~130 ns). ``threads`` workers (worker 0 is the calling thread)
    take the next free chunk until none is left, and the call returns when every chunk is done,
    so a worker the OS has not scheduled yet (a busy machine) delays nobody. A last partial
    chunk goes through a small scratch buffer. ``mapped_inputs`` lists the inputs that vary per
    sample (arrays of shape (N, n_in)); the others are shared by every sample. Outputs are
    arrays of shape (N, n_out) in C order, written in place. The result for each sample does
    not depend on the thread count or the chunk size. After :meth:`close` the calling thread
    does all the work.

    ``chunk=None`` (default) picks few, equal chunks: one per thread, between
    :data:`AUTO_CHUNK_MIN` and :data:`AUTO_CHUNK_MAX` samples each. Every chunk costs a few µs
    of Python (binding the buffers), so 512-sample chunks cost ~25% at N = 10⁴ for a cheap
    function (benchmarks/bench_task_terms.py).
    """

    def __init__(
        self,
        fn: ca.Function,
        n: int,
        mapped_inputs=None,
        threads: int | None = None,
        chunk: int | None = None,
        compile: bool = True,
    ):
        if n < 1:
            raise ConfigError(f"BatchEvaluator: n={n} must be >= 1")
        if chunk is not None and chunk < 1:
            raise ConfigError(f"BatchEvaluator: chunk={chunk} must be >= 1")
        self.fn = fn
        self.n = int(n)
        if chunk is None:
            want = max(1, int(threads or os.cpu_count() or 1))
            chunk = min(max(-(-self.n // want), AUTO_CHUNK_MIN), AUTO_CHUNK_MAX)
            chunk = -(-self.n // -(-self.n // chunk))  # equal chunks, no short tail
        self.chunk = min(int(chunk), self.n)
        self.mapped = set(range(fn.n_in())) if mapped_inputs is None else set(mapped_inputs)
        self.in_sizes = [fn.nnz_in(i) for i in range(fn.n_in())]
        self.out_sizes = [fn.nnz_out(i) for i in range(fn.n_out())]
        axes = [i in self.mapped for i in range(fn.n_in())]
        mapped_fn = _map_inputs(fn, self.chunk, axes)
        self.kernel = compile_function(mapped_fn) if compile else mapped_fn
        self.n_chunks = -(-self.n // self.chunk)
        self.threads = max(1, min(int(threads or os.cpu_count() or 1), self.n_chunks))
        self._buffers = [self.kernel.buffer() for _ in range(self.threads)]
        tail = self.n - (self.n_chunks - 1) * self.chunk
        self._tail = tail if tail != self.chunk else 0
        self._scratch_in = [np.zeros(self.chunk * s) for s in self.in_sizes]
        self._scratch_out = [np.zeros(self.chunk * s) for s in self.out_sizes]
        self._pool = ThreadPoolExecutor(max_workers=self.threads - 1) if self.threads > 1 else None
        self._call_lock = threading.Lock()

    def __call__(self, *args, out=None) -> list[np.ndarray]:
        fn = self.fn
        if len(args) != fn.n_in():
            raise ConfigError(f"{fn.name()} takes {fn.n_in()} inputs {fn.name_in()}, got {len(args)}")
        flat = []
        for i, a in enumerate(args):
            per = self.in_sizes[i] * (self.n if i in self.mapped else 1)
            flat.append(_flat(a, per, fn, i))
        if out is None:
            out = [np.empty((self.n, s)) for s in self.out_sizes]
        outs_flat = [o.reshape(-1) for o in out]
        for i, o in enumerate(outs_flat):
            if o.dtype != np.float64 or o.size != self.n * self.out_sizes[i] or not np.shares_memory(o, out[i]):
                raise ConfigError(
                    f"{fn.name()}: out[{i}] must be a contiguous float64 array of shape ({self.n}, {self.out_sizes[i]})"
                )
        with self._call_lock:
            job = _Job(self.n_chunks, flat, outs_flat)
            pool = self._pool
            helpers = [pool.submit(self._work, w, job) for w in range(1, self.threads)] if pool is not None else []
            self._work(0, job)
            # wait for the chunks the other workers took; a worker that has not started took none
            job.finished.wait()
            if job.error is not None:
                for fut in helpers:  # let every worker stop before the buffers are reused
                    fut.result()
                raise job.error
        return out

    def _work(self, worker: int, job: _Job) -> None:
        buf, trigger = self._buffers[worker]
        c = self.chunk
        flat, outs_flat = job.flat, job.outs_flat
        while True:
            k = next(job.counter)  # the next chunk nobody has taken (atomic: itertools.count holds the GIL)
            if k >= self.n_chunks:
                return
            try:
                self._chunk(buf, trigger, k, c, flat, outs_flat)
            except BaseException as exc:  # noqa: BLE001 - re-raised in the calling thread
                job.fail(exc)
                return
            job.chunk_done()

    def _chunk(self, buf, trigger, k: int, c: int, flat, outs_flat) -> None:
        a = k * c
        partial = self._tail and k == self.n_chunks - 1
        for i, arr in enumerate(flat):
            s = self.in_sizes[i]
            if i not in self.mapped:
                buf.set_arg(i, memoryview(arr))
            elif partial:
                scratch = self._scratch_in[i]
                scratch[: self._tail * s] = arr[a * s :]
                buf.set_arg(i, memoryview(scratch))
            else:
                buf.set_arg(i, memoryview(arr[a * s : (a + c) * s]))
        for i, arr in enumerate(outs_flat):
            s = self.out_sizes[i]
            buf.set_res(i, memoryview(self._scratch_out[i] if partial else arr[a * s : (a + c) * s]))
        trigger()
        if partial:
            for i, arr in enumerate(outs_flat):
                s = self.out_sizes[i]
                arr[a * s :] = self._scratch_out[i][: self._tail * s]

    def close(self):
        if self._pool is not None:
            self._pool.shutdown(wait=False)
            self._pool = None


class _Job:
    """One BatchEvaluator call: the chunk counter shared by the workers and their completion."""

    def __init__(self, n_chunks: int, flat, outs_flat):
        self.counter = itertools.count()
        self.flat, self.outs_flat = flat, outs_flat
        self.n_chunks = n_chunks
        self.done = 0
        self.error: BaseException | None = None
        self.finished = threading.Event()
        self._lock = threading.Lock()

    def chunk_done(self) -> None:
        with self._lock:
            self.done += 1
            if self.done == self.n_chunks:
                self.finished.set()

    def fail(self, exc: BaseException) -> None:
        with self._lock:
            if self.error is None:
                self.error = exc
        self.finished.set()


def _map_inputs(fn: ca.Function, n: int, mapped: list[bool]) -> ca.Function:
    """``fn`` mapped over n samples for the inputs flagged in ``mapped``, the others shared."""
    if n == 1:
        return fn
    if all(mapped):
        return fn.map(n, "serial")
    reduce_in = [i for i, m in enumerate(mapped) if not m]
    return fn.map(f"{fn.name()}_map{n}", "serial", n, reduce_in, [])
