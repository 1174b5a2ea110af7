"""Where the step kernel spends its time, by address: perf samples of Taichi's JIT code.

    python -m benchmarks.kernel_profile [--seconds 8] [--top 15] [--out DIR]

Taichi's CPU kernels are JIT code without symbols, so ``perf report`` shows bare
addresses. This script starts a process that advances the settled bed of
``assets/scenes/partial.toml`` (the bench's cached ``settled-175``, one thread), samples it
with ``perf record`` while it steps, dumps the sampled code from the live process with
``gdb``, disassembles it with ``objdump`` and writes ``DIR/annotated.txt`` (each
instruction with its sample count). It prints the share of samples in JIT code and the
hottest 64-byte blocks (offsets from the start of the dump). Needs perf (with
``perf_event_paranoid`` <= 2), gdb and objdump.

Its numbers: docs/performance.md, 'Where a step's time goes' ("The profile is flat").
"""

import argparse
import collections
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]  # the stepping process runs this checkout's code

def child(ready: str) -> None:
    """Step the settled bed until killed; touch ``ready`` once warm."""
    from tigrain.protocol.beds import settled_simulation

    _, sim = settled_simulation("assets/scenes/partial.toml", [], 1)
    sim.step(2000, dt=1e-6)
    Path(ready).touch()
    while True:
        sim.step(10000, dt=1e-6)
        sim.engine.event_count.fill(0)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=8.0)
    p.add_argument("--top", type=int, default=15)
    p.add_argument("--out", type=Path, default=Path("runs/kernel-profile"))
    p.add_argument("--child", help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.child:
        child(a.child)
        return 0
    a.out.mkdir(parents=True, exist_ok=True)
    ready = Path(tempfile.mkdtemp()) / "ready"
    env = dict(os.environ, TIGRAIN_THREADS="1")
    proc = subprocess.Popen([sys.executable, "-m", "benchmarks.kernel_profile", "--child",
                             str(ready)], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        while not ready.exists():
            if proc.poll() is not None:
                raise SystemExit("the stepping process ended before it was ready")
            time.sleep(0.2)
        data = a.out / "perf.data"
        subprocess.run(["perf", "record", "-q", "-F", "4000", "-o", str(data), "-p",
                        str(proc.pid), "--", "sleep", str(a.seconds)], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.kill(proc.pid, signal.SIGSTOP)  # hold the code in place for the dump
        script = subprocess.run(["perf", "script", "-i", str(data), "-F", "ip,dso"],
                                capture_output=True, text=True, check=True).stdout
        counts, total = collections.Counter(), 0
        for line in script.splitlines():
            fields = line.split()
            if not fields:
                continue
            total += 1
            if len(fields) > 1 and re.search(r"\.so|kallsyms|vdso", fields[1]):
                continue
            counts[int(fields[0], 16)] += 1
        jit = sum(counts.values())
        top = max(counts, key=counts.get)
        near = [x for x in counts if abs(x - top) < 1 << 18]  # the kernel's code
        lo, hi = min(near) // 4096 * 4096, (max(near) // 4096 + 1) * 4096
        dump = a.out / "kernel.bin"
        subprocess.run(["gdb", "-p", str(proc.pid), "-batch", "-ex",
                        f"dump binary memory {dump} {lo:#x} {hi:#x}"], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    finally:
        proc.kill()
        proc.wait()
    asm = subprocess.run(["objdump", "-D", "-b", "binary", "-m", "i386:x86-64",
                          f"--adjust-vma={lo:#x}", str(dump)], capture_output=True,
                         text=True, check=True).stdout
    lines = []
    for line in asm.splitlines():
        m = re.match(r"\s*([0-9a-f]+):\s*(.*)", line)
        if m:
            addr = int(m.group(1), 16)
            lines.append(f"{addr - lo:#07x} {counts.get(addr, 0):6d}  {m.group(2)}")
    (a.out / "annotated.txt").write_text("\n".join(lines) + "\n")
    in_dump = sum(n for x, n in counts.items() if lo <= x < hi)
    blocks = collections.Counter()
    for x, n in counts.items():
        if lo <= x < hi:
            blocks[(x - lo) // 64 * 64] += n
    print(f"{total} samples, {jit} in JIT code ({100 * jit / max(total, 1):.1f} %), "
          f"{in_dump} in the dumped kernel ({hi - lo} bytes)")
    print("hottest 64-byte blocks (offset: samples, % of the kernel's, cumulative %):")
    acc = 0
    for off, n in blocks.most_common(a.top):
        acc += n
        print(f"  {off:#07x}: {n:6d} {100 * n / in_dump:5.1f} {100 * acc / in_dump:6.1f}")
    print(f"annotated disassembly: {a.out / 'annotated.txt'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
