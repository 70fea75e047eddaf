"""Run an exported controller for N steps through ctypes with the allocation counter preloaded.

argv: library, shim, steps, dt, n_x, n_u; prints "allocs_new frees_new bytes_new allocs_step frees_step allocs_free
frees_free bytes_after rss_growth_kb" (counts from tests/data/alloc_counter.c)."""

import ctypes
import sys

import numpy as np

lib_path, shim_path, steps, dt = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
nx, nu = int(sys.argv[5]), int(sys.argv[6])
shim = ctypes.CDLL(shim_path)
lib = ctypes.CDLL(lib_path)
x0 = np.ctypeslib.as_array((ctypes.c_double * nx).in_dll(lib, "nspi_x0"))
plant = lib.nspi_model_step
plant.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p]
shim.counted_new.restype = ctypes.c_void_p
shim.counted_new.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
shim.counted_step.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p]
shim.counted_free.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
fn = {
    name: ctypes.cast(getattr(lib, name), ctypes.c_void_p)
    for name in ("nspi_controller_new", "nspi_controller_step", "nspi_controller_free")
}
counts = np.zeros(3, dtype=np.int64)


def read():
    shim.counter_read(counts.ctypes.data_as(ctypes.c_void_p))
    return counts.copy()


def rss_kb() -> int:
    with open("/proc/self/status") as fh:
        return next(int(line.split()[1]) for line in fh if line.startswith("VmRSS"))


x = np.array(x0, dtype=float)
u = np.zeros(nu)
xn = np.zeros(nx)
c = shim.counted_new(fn["nspi_controller_new"], None)
after_new = read()
rss0 = None
for i in range(steps):
    status = shim.counted_step(fn["nspi_controller_step"], c, i * dt, x.ctypes.data, u.ctypes.data)
    assert status == 0, (i, status)
    plant(c, x.ctypes.data, u.ctypes.data, dt, xn.ctypes.data)
    x[:] = xn
    if i == 10:
        rss0 = rss_kb()
after_steps = read()
rss_growth = rss_kb() - rss0
shim.counted_free(fn["nspi_controller_free"], c)
after_free = read()
print(*after_new, *(after_steps - after_new)[:2], *(after_free - after_steps)[:2], after_free[2], rss_growth)
