"""The only place that calls ``ti.init``: arch, precision and threads, chosen once a process."""

from __future__ import annotations

import atexit
import contextlib
import os
import sys
import time
from pathlib import Path

import taichi as ti

from .errors import TigrainError
from .locks import locked

_state: dict = {}


def init(arch: str = "cpu", precision: str = "f64", threads: int | None = None,
         debug: bool = False, once: bool = False) -> None:
    """Initialise Taichi once; a second call with other settings is an error.

    ``threads`` caps the CPU thread pool (the TIGRAIN_THREADS environment variable wins;
    else all cores). ``precision`` sets the default real type of every field. With
    ``once``, a later call only checks arch and precision (the pool is already made).
    """
    if os.environ.get("TIGRAIN_THREADS"):
        threads = int(os.environ["TIGRAIN_THREADS"])
    key = (arch, precision, threads, debug)
    if _state:
        if once and _state["key"][:2] == key[:2]:
            return
        if _state["key"] != key:
            raise TigrainError(
                f"Taichi is already initialised with {_state['key']}; one process runs one "
                f"(arch, precision, threads) setting, asked for {key}")
        return
    archs = {"cpu": ti.cpu, "cuda": ti.cuda}
    if arch not in archs:
        raise TigrainError(f"arch {arch!r}: must be one of {', '.join(archs)}")
    # Taichi's advanced IR optimisations are off by default (TIGRAIN_TI_ADVANCED_OPT=1
    # turns them on). On, they compile the engine's kernel in over a minute instead of 2 s
    # (cached afterwards), give other bits and no faster steps (docs/performance.md,
    # "Host reads and Taichi's advanced optimisations"). They once made results depend
    # on where launches split the step loop: a component load of a vector field element
    # (`field[s][1]`) after a whole-vector store in the same serial loop read stale
    # values; the engine now loads whole vectors (Engine.sleeper_q_y and friends) and
    # tests/test_batch.py checks split invariance.
    # Taichi's fast math (on by default) gives LLVM the reassoc, ninf and nsz flags (seen
    # in the optimised IR; not nnan, so ti.max keeps its NaN handling: geometry.fmax, and
    # the step's machine code holds no fused multiply-add); TIGRAIN_TI_FAST_MATH=0 turns
    # it off for experiments (docs/performance.md).
    kwargs = dict(arch=archs[arch], default_fp=ti.f64 if precision == "f64" else ti.f32,
                  default_ip=ti.i32, debug=debug, log_level=ti.WARN,
                  advanced_optimization=os.environ.get("TIGRAIN_TI_ADVANCED_OPT") == "1",
                  fast_math=os.environ.get("TIGRAIN_TI_FAST_MATH", "1") != "0")
    kwargs.update(ti_options(os.environ.get("TIGRAIN_TI_OPTIONS", "")))
    if threads:
        kwargs["cpu_max_num_threads"] = int(threads)
    if not debug and os.environ.get("TIGRAIN_TI_SOURCE_EXCERPTS") != "1":
        _short_positions()
    if os.environ.get("TIGRAIN_TI_SOURCE_CACHE") != "0":
        _source_once()
    cache_on = _offline_cache_on(kwargs)
    if cache_on:
        clear_stale_cache_lock(_offline_cache_dir(kwargs))
    ti.init(**kwargs)
    _state["key"] = key
    if cache_on:
        _state["cache_dir"] = _offline_cache_dir(kwargs)
        atexit.register(finish_in_turn)


# Taichi's offline cache (compiled kernels, reused by later processes) guards its index
# with a lock file made with O_EXCL and removed when done (taichi/util/lock.h): a process
# that finds it tries five times 50 ms apart, then goes on without the cache. A process
# killed while holding it (the lock is held while a process reads the index at its first
# compile and while it writes the index at exit) leaves it behind, and every later process
# then compiles every kernel afresh (10-11 s more a process for the bench's engine here)
# and prints three "Lock ... failed" warnings. Taichi holds it for well under a second, so
# one older than this is left by a process that is gone.
STALE_CACHE_LOCK_S = 600.0
CACHE_LOCK_NAME = "ticache.lock"  # Taichi's name for it, inside the cache folder


#: tigrain's own lock in Taichi's cache folder, held while a process finalises Taichi at exit
EXIT_LOCK_NAME = "tigrain-exit.lock"


def finish_in_turn() -> None:
    """Finalise Taichi (``ti.reset``), which writes the offline cache's index, holding
    tigrain's lock in the cache folder; registered at exit by :func:`init`.

    Left to itself, Taichi writes the index when the process ends, under its ``O_EXCL``
    lock (above): of two processes ending within its 250 ms of retries, say a sweep's
    workers or the tests' (two "Lock ... failed" warnings a parallel suite run here), one
    gives up and its new kernels are not stored, to be compiled again by the next process.
    Holding this lock, processes ending together write in turn. A failure is said on
    stderr; the process ends anyway."""
    cache_dir = _state.pop("cache_dir", None)
    if cache_dir is None or not _state:
        return
    # a folder not made yet (Taichi makes it) holds nothing to take turns on
    turn = (locked(Path(cache_dir) / EXIT_LOCK_NAME) if Path(cache_dir).is_dir()
            else contextlib.nullcontext())
    try:
        with turn:
            ti.reset()
    except Exception as err:  # noqa: BLE001 - at exit: say it, and end
        print(f"tigrain: finalising Taichi at exit failed: {type(err).__name__}: {err}",
              file=sys.stderr)
    _state.clear()


def _offline_cache_on(kwargs: dict) -> bool:
    """Whether ti.init will use the offline cache: its argument, else TI_OFFLINE_CACHE,
    else on (ti.init's default)."""
    if "offline_cache" in kwargs:
        return bool(kwargs["offline_cache"])
    env = os.environ.get("TI_OFFLINE_CACHE", "").strip()
    return env != "0" if env else True


def _offline_cache_dir(kwargs: dict) -> Path:
    """The folder Taichi will keep its offline cache in: the ti.init argument, else
    TI_OFFLINE_CACHE_FILE_PATH, else Taichi's default (as ti.init itself resolves it)."""
    path = (kwargs.get("offline_cache_file_path")
            or os.environ.get("TI_OFFLINE_CACHE_FILE_PATH")
            or ti.lang.impl.default_cfg().offline_cache_file_path)
    return Path(path)


def clear_stale_cache_lock(cache_dir: Path,
                           max_age_s: float = STALE_CACHE_LOCK_S) -> Path | None:
    """Remove Taichi's offline-cache lock in ``cache_dir`` if it is older than
    ``max_age_s`` (left by a process that ended while holding it), saying so on stderr;
    return the removed path, else None. Checked and removed under tigrain's own lock, so
    that two tigrain processes starting together do not both act on it."""
    lock = Path(cache_dir) / CACHE_LOCK_NAME
    if not lock.exists():  # the common case: no file made, nothing locked
        return None
    try:
        with locked(Path(cache_dir) / "tigrain-stale-lock.lock"):
            age = time.time() - lock.stat().st_mtime
            if age <= max_age_s:
                return None
            lock.unlink()
    except FileNotFoundError:  # another process removed it, or Taichi released it
        return None
    except OSError as err:  # a read-only cache: Taichi will say what it says
        print(f"tigrain: could not remove a stale Taichi cache lock {lock}: {err}",
              file=sys.stderr)
        return None
    print(f"tigrain: removed Taichi's offline-cache lock {lock}, left {age / 60:.0f} min "
          "ago by a process that ended while holding it (without this, every kernel is "
          "compiled afresh)", file=sys.stderr)
    return lock


def ti_options(text: str) -> dict:
    """Taichi compile options from ``TIGRAIN_TI_OPTIONS`` (``name=value,name=value``), for
    experiments such as ``python -m benchmarks.paired . . --new-env TIGRAIN_TI_OPTIONS=flatten_if=1``:
    each name must be a field of Taichi's compile configuration; values are booleans
    (``true``/``false``, ``1``/``0`` for a boolean field), integers or floats. Taichi's
    offline cache keeps kernels compiled under other options apart (checked with
    ``flatten_if``). A name given here overrides the engine's own setting of it
    (``fast_math``, ``advanced_optimization``)."""
    cfg = ti.lang.impl.default_cfg()
    out = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        name, eq, value = item.partition("=")
        if not eq or not hasattr(cfg, name) or name.startswith("_"):
            raise TigrainError(f"TIGRAIN_TI_OPTIONS: {item!r} is not name=value with a name "
                               "of Taichi's compile configuration (e.g. flatten_if=1)")
        current = getattr(cfg, name)
        if isinstance(current, bool):
            if value.lower() not in ("1", "0", "true", "false"):
                raise TigrainError(f"TIGRAIN_TI_OPTIONS: {name} takes true or false, not "
                                   f"{value!r}")
            out[name] = value.lower() in ("1", "true")
        elif isinstance(current, (int, float)):
            try:
                out[name] = type(current)(value)
            except ValueError:
                kind = "an integer" if isinstance(current, int) else "a number"
                raise TigrainError(f"TIGRAIN_TI_OPTIONS: {name} takes {kind}, not "
                                   f"{value!r}") from None
        else:
            raise TigrainError(f"TIGRAIN_TI_OPTIONS: {name} is not a boolean or number "
                               "option")
    return out


def _short_positions() -> None:
    """Taichi's front end formats, for every statement of every kernel it compiles, the
    source line with a caret under it (``ASTTransformerContext.get_pos_info``; the debug
    info of the statement, used in error messages): about 2 s of CPU a process for the
    engine, before the offline cache is consulted (docs/performance.md). Here it keeps the
    file, line and function and leaves the excerpt out. Debug runs and
    TIGRAIN_TI_SOURCE_EXCERPTS=1 keep Taichi's own; other Taichi versions are left alone."""
    try:
        from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext
    except ImportError:  # pragma: no cover - another Taichi layout
        return
    if (getattr(ASTTransformerContext.get_pos_info, "_tigrain", False)
            or ti.__version__ != (1, 7, 4)):
        return

    def get_pos_info(self, node):
        return (f'File "{self.file}", line {node.lineno + self.lineno_offset}, '
                f"in {self.func.func.__name__}:\n")

    get_pos_info._tigrain = True
    ASTTransformerContext.get_pos_info = get_pos_info


def _source_once() -> None:
    """Taichi's front end reads a function's source afresh each time it inlines a call of
    it (``kernel_impl._get_tree_and_ctx``: ``inspect.getsourcelines``, whose block search
    tokenizes the file, and ``textwrap.fill`` of every line): about 780 times for the
    engine's kernels, once for each call site of each ``ti.func``. Here the file name, the
    lines and the first line number are kept per function and the rest runs as Taichi's
    own (a fresh ``ast.parse`` each call: the transformer writes into the tree). The same
    kernels; other Taichi versions are left alone."""
    try:
        from taichi.lang import kernel_impl
    except ImportError:  # pragma: no cover - another Taichi layout
        return
    original = getattr(kernel_impl, "_get_tree_and_ctx", None)
    if (original is None or getattr(original, "_tigrain", False)
            or ti.__version__ != (1, 7, 4)):
        return
    import ast
    import textwrap

    from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext

    sources: dict = {}

    def source_of(func):
        if func not in sources:
            src, start = kernel_impl.getsourcelines(func)
            src = [textwrap.fill(line, tabsize=4, width=9999) for line in src]
            sources[func] = (kernel_impl.getsourcefile(func), src, start,
                             textwrap.dedent("\n".join(src)))
        return sources[func]

    def _get_tree_and_ctx(self, excluded_parameters=(), is_kernel=True, arg_features=None,
                          args=None, ast_builder=None, is_real_function=False):
        file, src, start_lineno, text = source_of(self.func)
        tree = ast.parse(text)
        tree.body[0].decorator_list = []
        global_vars = kernel_impl._get_global_vars(self.func)
        if is_kernel or is_real_function:
            for i in self.template_slot_locations:
                global_vars[self.arguments[i].name] = args[i]
        return tree, ASTTransformerContext(
            excluded_parameters=excluded_parameters, is_kernel=is_kernel, func=self,
            arg_features=arg_features, global_vars=global_vars, argument_data=args,
            src=list(src), start_lineno=start_lineno, file=file, ast_builder=ast_builder,
            is_real_function=is_real_function)

    _get_tree_and_ctx._tigrain = True
    kernel_impl._get_tree_and_ctx = _get_tree_and_ctx


def initialised() -> bool:
    return bool(_state)


def arch_in_use() -> str:
    """The backend Taichi runs on ('x64', 'cuda', ...): asking for ``cuda`` on a machine
    without one falls back to the CPU with a warning, and a measurement must say so."""
    import taichi.lang.impl as impl

    return str(impl.current_cfg().arch).split(".")[-1]
