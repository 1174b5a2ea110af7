"""The Taichi set-up of tigrain.runtime: what it changes in Taichi's own behaviour."""

from pathlib import Path

import pytest
import taichi as ti

from tigrain import runtime


def test_kernel_compile_errors_still_name_file_line_and_function():
    """Taichi's per-statement source excerpts are left out (the front end's cost), but a
    kernel that does not compile is still located: file, line and function."""
    runtime.init(once=True)
    from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext

    assert getattr(ASTTransformerContext.get_pos_info, "_tigrain", False)

    @ti.kernel
    def does_not_compile() -> ti.i32:
        return name_that_is_not_defined + 1  # noqa: F821

    with pytest.raises(Exception) as err:
        does_not_compile()
    msg = str(err.value)
    src = Path(__file__).read_text().splitlines()
    line = 1 + next(k for k, s in enumerate(src) if s.strip().startswith("return name_that"))
    assert f'File "{__file__}", line {line}, in does_not_compile' in msg
    assert "name_that_is_not_defined" in msg


def test_sources_are_read_once_a_function_and_still_located():
    """The front end's source text is kept per function (``runtime._source_once``): a
    ``ti.func`` inlined at several call sites gives each its own result, and an error in
    it, reached from its second call site, still names its file and line."""
    runtime.init(once=True)
    from taichi.lang import kernel_impl

    assert getattr(kernel_impl._get_tree_and_ctx, "_tigrain", False)

    @ti.func
    def twice(x):
        return 2 * x

    @ti.kernel
    def calls(a: ti.i32) -> ti.i32:
        return twice(a) + twice(a + 1) * 10

    assert calls(3) == 6 + 80 and calls(5) == 10 + 120

    @ti.func
    def broken(x):
        return x + undefined_in_the_func  # noqa: F821

    @ti.kernel
    def reaches_it(a: ti.i32) -> ti.i32:
        return twice(a) + broken(a)

    with pytest.raises(Exception) as err:
        reaches_it(1)
    src = Path(__file__).read_text().splitlines()
    line = 1 + next(k for k, s in enumerate(src) if "undefined_in_the_func" in s
                    and s.strip().startswith("return"))
    assert f'File "{__file__}", line {line}, in broken' in str(err.value)


def test_ti_options_parse_and_name_what_is_wrong():
    """``TIGRAIN_TI_OPTIONS``: Taichi compile options for experiments, checked before
    ``ti.init`` (names of Taichi's compile configuration, typed values)."""
    from tigrain.errors import TigrainError

    assert runtime.ti_options("") == {}
    assert runtime.ti_options("flatten_if=1, opt_level=3,fast_math=false") == {
        "flatten_if": True, "opt_level": 3, "fast_math": False}
    for text, words in (("nonsense=1", "'nonsense=1' is not name=value"),
                        ("flatten_if", "'flatten_if' is not name=value"),
                        ("flatten_if=2", "flatten_if takes true or false"),
                        ("opt_level=high", "opt_level takes an integer")):
        with pytest.raises(TigrainError, match=words):
            runtime.ti_options(text)


def test_ti_options_reach_taichi(tmp_path):
    """The options are in the configuration Taichi runs with (a fresh process)."""
    import os
    import subprocess
    import sys

    code = ("from tigrain import runtime; runtime.init(threads=1); import taichi as ti; "
            "print('FLATTEN', ti.lang.impl.current_cfg().flatten_if)")
    env = dict(os.environ, TIGRAIN_TI_OPTIONS="flatten_if=1",
               TI_OFFLINE_CACHE_FILE_PATH=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "FLATTEN True" in out.stdout


def test_a_stale_taichi_cache_lock_is_removed_and_a_fresh_one_kept(tmp_path, capsys):
    """Taichi's offline-cache lock left by a killed process would make every later process
    compile every kernel afresh; one older than the limit is removed (and said), one that
    a live process may hold is left alone, and no lock means nothing done."""
    import os
    import time

    lock = tmp_path / runtime.CACHE_LOCK_NAME
    assert runtime.clear_stale_cache_lock(tmp_path) is None
    lock.touch()
    assert runtime.clear_stale_cache_lock(tmp_path) is None  # fresh: a process holds it
    assert lock.exists() and capsys.readouterr().err == ""
    old = time.time() - runtime.STALE_CACHE_LOCK_S - 60
    os.utime(lock, (old, old))
    assert runtime.clear_stale_cache_lock(tmp_path, max_age_s=1e9) is None
    assert lock.exists()
    assert runtime.clear_stale_cache_lock(tmp_path) == lock
    assert not lock.exists()
    err = capsys.readouterr().err
    assert str(lock) in err and "11 min ago" in err


def test_init_removes_a_stale_lock_and_taichi_then_uses_its_cache(tmp_path):
    """In a fresh process, runtime.init clears the stale lock of the cache folder Taichi
    is told to use (TI_OFFLINE_CACHE_FILE_PATH), so Taichi takes its lock without a
    warning; with the offline cache off the lock is not touched."""
    import os
    import subprocess
    import sys
    import time

    cache = tmp_path / "cache"
    cache.mkdir()
    lock = cache / runtime.CACHE_LOCK_NAME
    script = tmp_path / "one_kernel.py"  # a file: Taichi reads a kernel's source
    script.write_text("from tigrain import runtime\nruntime.init(threads=1)\n"
                      "import taichi as ti\nx = ti.field(ti.f64, 4)\n\n\n"
                      "@ti.kernel\ndef k():\n    for i in x:\n        x[i] = i\n\n\n"
                      "k()\nprint('SUM', x.to_numpy().sum())\n")

    def run(**extra):
        env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(cache), **extra)
        out = subprocess.run([sys.executable, str(script)], env=env, capture_output=True,
                             text=True, timeout=120)
        assert out.returncode == 0, out.stderr[-2000:]
        assert "SUM 6.0" in out.stdout
        return out.stderr

    old = time.time() - 2 * runtime.STALE_CACHE_LOCK_S
    lock.touch()
    os.utime(lock, (old, old))
    err = run(TI_OFFLINE_CACHE="0")
    assert lock.exists() and "removed Taichi's offline-cache lock" not in err
    err = run()
    assert "removed Taichi's offline-cache lock" in err and str(lock) in err
    assert "Lock" not in err.replace("offline-cache lock", "")  # Taichi's own warning
    assert not lock.exists()  # Taichi took it and released it
    assert any(cache.glob("*.tic"))  # and wrote its cache there


def test_processes_ending_together_write_the_cache_in_turn(tmp_path):
    """A process finalises Taichi at exit holding tigrain's lock in the cache folder
    (runtime.finish_in_turn). Here the test holds that lock and, while it does, Taichi's
    own lock file as a process writing the index would: the child, ending meanwhile,
    waits for its turn instead of finding Taichi's lock taken (its "Lock ... failed"
    warning) and leaving its kernel out of the cache. Without the turn the child ends
    within the lock's lifetime and this fails."""
    import os
    import subprocess
    import sys
    import time

    from tigrain.locks import locked

    cache = tmp_path / "cache"
    cache.mkdir()
    script = tmp_path / "one_kernel.py"
    script.write_text("import time\nfrom tigrain import runtime\nruntime.init(threads=1)\n"
                      "import taichi as ti\nx = ti.field(ti.f64, 4)\n\n\n"
                      "@ti.kernel\ndef k():\n    for i in x:\n        x[i] = 2 * i\n\n\n"
                      "k()\nprint('SUM', x.to_numpy().sum(), flush=True)\ntime.sleep(0.5)\n")
    env = dict(os.environ, TI_OFFLINE_CACHE_FILE_PATH=str(cache))
    taichi_lock = cache / runtime.CACHE_LOCK_NAME
    with locked(cache / runtime.EXIT_LOCK_NAME):
        child = subprocess.Popen([sys.executable, str(script)], env=env, text=True,
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        line = child.stdout.readline()
        while line.startswith("[Taichi]"):  # the banner
            line = child.stdout.readline()
        assert line.strip() == "SUM 12.0"  # compiled and ran; it ends in 0.5 s
        taichi_lock.touch()  # another process writing the index
        time.sleep(2.0)
        assert child.poll() is None  # waiting for its turn
        taichi_lock.unlink()
    _, err = child.communicate(timeout=120)
    assert child.returncode == 0, err[-2000:]
    assert "Lock" not in err and "finalising Taichi" not in err
    assert any(cache.glob("*.tic"))  # its kernel was stored
