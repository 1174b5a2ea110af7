"""Regenerate ``assets/blueprint.rbl`` from the one blueprint definition, ``tigrain.io.style.make_blueprint``.

Run ``python assets/make_blueprint.py`` after changing the layout. Recordings carry the same
blueprint themselves; the ``.rbl`` file is for opening several runs at once
(``rerun assets/blueprint.rbl runs/*.rrd``, with each run's drawn layers from ``tigrain view
RUN.rrd --drawn-to RUN.drawn.rrd`` to see the grains) or resetting a viewer's layout.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from tigrain.io.style import save_blueprint


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "-o", "--output", type=Path, default=Path(__file__).resolve().parent / "blueprint.rbl",
        help="where to write the .rbl (default: next to this script)",
    )
    args = parser.parse_args(argv)
    path = save_blueprint(args.output)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
