"""The only place that calls ``ti.init``: arch, precision and threads, chosen once a process."""

from __future__ import annotations

import os

import taichi as ti

from .errors import TigrainError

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
    ti.init(**kwargs)
    _state["key"] = key


def ti_options(text: str) -> dict:
    """Taichi compile options from ``TIGRAIN_TI_OPTIONS`` (``name=value,name=value``), for
    experiments such as ``benchmarks/paired.py . . --new-env TIGRAIN_TI_OPTIONS=flatten_if=1``:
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
