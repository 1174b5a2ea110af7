"""Do two threads of one process run two cores' worth of work here? Three probes.

    python -m benchmarks.threads

1. A Taichi kernel whose top-level loop has 1 or 2 long iterations (a chain of ``sin``),
   on a 2-thread pool: ideal time ratio 1.0.
2. The same pool on a loop of 4 M short iterations, against a 1-thread pool: ideal 0.5.
3. ``hashlib.sha256`` (releases the GIL) on 64 MiB, 4 times, in 1 thread, then the same
   work twice in 2 threads: ideal ratio 1.0.

Its numbers: docs/performance.md, 'Batched scenes on two threads'.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import threading
import time

TAICHI_PROBE = r"""
import sys, time, taichi as ti
ti.init(arch=ti.cpu, cpu_max_num_threads=int(sys.argv[1]), default_fp=ti.f64, log_level=ti.WARN)
b = ti.field(ti.f64, shape=(1 << 22,))

@ti.kernel
def long_iterations(S: ti.i32, n: ti.i32):
    ti.loop_config(block_dim=1)
    for s in range(S):
        x = 0.0
        for k in range(n):
            x = ti.sin(x + 1.0)
        b[s] = x

@ti.kernel
def short_iterations(n: ti.i32):
    for i in range(1 << 22):
        x = 0.0
        for k in range(n):
            x = ti.sin(x + i)
        b[i] = x

def timed(f, *a):
    f(*a[:-1], 10)
    t = time.perf_counter()
    f(*a)
    return time.perf_counter() - t

if sys.argv[2] == "long":
    one, two = timed(long_iterations, 1, 20_000_000), timed(long_iterations, 2, 20_000_000)
    print(f"{one:.3f} {two:.3f}")
else:
    print(f"{timed(short_iterations, 20):.3f}")
"""


def taichi(threads: int, which: str) -> list[float]:
    import tempfile

    # Taichi reads a kernel's source from its file: the probe needs one
    with tempfile.NamedTemporaryFile("w", suffix=".py", delete=False) as fh:
        fh.write(TAICHI_PROBE)
    try:
        out = subprocess.run([sys.executable, fh.name, str(threads), which],
                             capture_output=True, text=True, check=True).stdout
    finally:
        os.unlink(fh.name)
    last = [ln for ln in out.splitlines() if ln and not ln.startswith("[Taichi]")][-1]
    return [float(x) for x in last.split()]


def hashing() -> tuple[float, float]:
    data = os.urandom(64 << 20)

    def work():
        for _ in range(4):
            hashlib.sha256(data).digest()

    t = time.perf_counter()
    work()
    one = time.perf_counter() - t
    threads = [threading.Thread(target=work) for _ in range(2)]
    t = time.perf_counter()
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    return one, time.perf_counter() - t


def main() -> int:
    one, two = taichi(2, "long")
    print(f"taichi, 2-thread pool: 1 long iteration {one:.3f} s, 2 of them {two:.3f} s "
          f"(ratio {two / one:.2f}, ideal 1.0)")
    (t1,), (t2,) = taichi(1, "short"), taichi(2, "short")
    print(f"taichi, 4 M short iterations: 1 thread {t1:.3f} s, 2 threads {t2:.3f} s "
          f"(ratio {t2 / t1:.2f}, ideal 0.5)")
    one, two = hashing()
    print(f"hashlib: 1 thread {one:.3f} s, twice the work in 2 threads {two:.3f} s "
          f"(ratio {two / one:.2f}, ideal 1.0)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
