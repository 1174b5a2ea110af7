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
