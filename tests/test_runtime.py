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
