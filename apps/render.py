"""``tigrain render RUN.rrd -o DIR|FILE.mp4``: draw a recording's frames off-screen.

Frames are drawn with matplotlib's Agg backend (no display needed) from the exact poses in the
recording (``analysis.io``): grain outlines, walls, the sleeper, and a title with the time, the
loading cycle and the settlement. Output is ``frame_00000.png ...`` in a folder, or an H.264
``.mp4`` (yuv420p, even frame size) written through imageio-ffmpeg.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from apps.cli import UserError
from tigrain.io.drawing import sleeper_size
from tigrain.io.schema import PATH_POSE

HELP = "draw a recording's frames off-screen, as PNGs or a video"

#: Scene keys tried, in order, for the load frequency (Hz) used to number cycles.
FREQUENCY_KEYS = ("load.frequency", "load.f", "frequency")

_VIDEO_SUFFIXES = (".mp4", ".mkv", ".mov", ".avi", ".webm", ".gif")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run", help="recording file (.rrd)")
    parser.add_argument("-o", "--output", required=True, help="folder for PNG frames, or a .mp4 file")
    parser.add_argument("--fps", type=float, default=30.0, help="video frame rate (default 30)")
    parser.add_argument("--every", type=int, default=1, help="draw every K-th recorded frame (default 1)")
    parser.add_argument("--width", type=int, default=960, help="frame width in pixels (default 960)")
    parser.add_argument(
        "--color",
        choices=("residual", "contacts", "none"),
        default="residual",
        help="grain colour: the per-grain value logged with the frames (residual), "
        "contacts per grain, or none (default residual; falls back to none if not recorded)",
    )
    parser.add_argument("--max-frames", type=int, default=None, help="stop after M frames")
    parser.add_argument("--contacts", action="store_true", help="also draw the contact network, if recorded")
    parser.add_argument("--full-container", action="store_true",
                        help="draw the whole container (default: the bed and the sleeper with a "
                             "margin, from the frames once the sleeper is placed)")


# ---------------------------------------------------------------------------------------------
# Frame selection and labels
# ---------------------------------------------------------------------------------------------


def frame_indices(n_frames: int, every: int, max_frames: int | None) -> np.ndarray:
    """Indices of the recorded frames to draw."""
    idx = np.arange(0, n_frames, every)
    return idx[:max_frames] if max_frames is not None else idx


def load_frequency(scene: dict[str, Any]) -> float | None:
    """Load frequency in Hz from the scene (first of :data:`FREQUENCY_KEYS`), or None."""
    for key in FREQUENCY_KEYS:
        value = scene.get(key)
        if isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0:
            return float(value)
    return None


def frame_title(name: str, t: float, frequency: float | None, settlement: float | None) -> str:
    """Title line: name, time (s), cycle number (or the pre-load phase), settlement (mm)."""
    parts = [name] if name else []
    parts.append(f"t = {t:+.4f} s")
    if t < 0:
        parts.append("before loading")
    elif frequency is not None:
        # a frame at the end of cycle n (t = n / f, stored to the nanosecond) belongs to
        # cycle n; t = 0 is the start
        n = math.ceil(round(t * frequency, 6))
        parts.append(f"cycle {n}" if n >= 1 else "load starts")
    if settlement is not None and np.isfinite(settlement):
        parts.append(f"h = {settlement * 1e3:.3f} mm")
    return "   ".join(parts)


# ---------------------------------------------------------------------------------------------
# Progress
# ---------------------------------------------------------------------------------------------


class _Progress:
    """tqdm on a terminal; plain lines (about every 10 %) otherwise."""

    def __init__(self, total: int, desc: str):
        self.total = total
        self.desc = desc
        self.done = 0
        self._bar = None
        self._next_line = 0
        if sys.stderr.isatty():
            try:
                from tqdm import tqdm

                self._bar = tqdm(total=total, desc=desc, unit="frame", file=sys.stderr)
            except ImportError:
                self._bar = None

    def update(self) -> None:
        self.done += 1
        if self._bar is not None:
            self._bar.update(1)
        elif self.done >= self._next_line or self.done == self.total:
            print(f"{self.desc}: {self.done}/{self.total} frames", file=sys.stderr, flush=True)
            self._next_line = self.done + max(1, self.total // 10)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


# ---------------------------------------------------------------------------------------------
# Drawing
# ---------------------------------------------------------------------------------------------


class FrameDrawer:
    """One matplotlib figure reused for every frame; :meth:`draw` returns an (H, W, 3) uint8 image."""

    def __init__(self, run: Any, width_px: int, color: str, contacts: bool,
                 full_container: bool = False):
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.collections import LineCollection, PolyCollection
        from matplotlib.figure import Figure
        from matplotlib.patches import Rectangle

        self.run = run
        geo = run.geometry()
        self.width_m = geo["container_width"]
        self.height_m = geo["container_height"]
        self.sleeper_w, self.sleeper_h = sleeper_size(self.width_m, self.height_m, geo.get("sleeper_width"),
                                                      geo.get("sleeper_height"))
        self.verts, self.nverts = run.grain_shapes()
        self.t, self.pos, self.angle = run.grain_frames()

        try:
            self.sleeper_t, self.sleeper_y = run.sleeper_frames()
        except KeyError:
            self.sleeper_t = self.sleeper_y = None
        try:
            self.settle_t, self.settle_h = run.settlement
        except KeyError:
            self.settle_t = self.settle_h = None
        self.contact_t = self.contact_segments = None
        if contacts:
            try:
                self.contact_t, self.contact_segments = run.contact_frames()
            except KeyError:
                pass
        self.frequency = load_frequency(run.scene)
        name = run.scene.get("name")
        self.name = name if isinstance(name, str) else ""

        import matplotlib

        self.values = None
        self.norm = None
        self.cmap = None
        self.legend = None  # (colour bar label, ticks or None)
        if color == "residual":
            try:
                _, values = run.grain_values()
                self.values = values * 1e3  # m -> mm
                finite = self.values[np.isfinite(self.values)]
                lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
                self.norm = matplotlib.colors.Normalize(lo, hi if hi > lo else lo + 1.0)
                self.cmap = matplotlib.colormaps["viridis"]
                self.legend = ("residual vertical displacement since loading (mm)", None)
            except KeyError:
                print("tigrain render: this recording holds no per-grain residual displacement; "
                      "the grains are drawn in one colour (as --color none)", file=sys.stderr)
        elif color == "contacts":
            try:
                _, counts = run.grain_contact_counts()
                self.values = counts.astype(np.float64)
                self.norm = matplotlib.colors.BoundaryNorm(np.arange(-0.5, 7.5, 1.0), 7, clip=True)
                self.cmap = matplotlib.colormaps["viridis"].resampled(7)
                self.legend = ("contacts per grain (6: six or more)", list(range(7)))
            except KeyError:
                print("tigrain render: this recording holds no contact counts; the grains are "
                      "drawn in one colour (as --color none)", file=sys.stderr)

        # World extent: the bed and the sleeper with a margin, from the frames once the
        # sleeper is placed (the grains falling from the generation's lattice before it are
        # cut off), or the last frame without a sleeper; the whole container with
        # ``full_container``.
        inside = np.arange(self.verts.shape[1]) < self.nverts[:, None]
        r_max = float(np.max(np.hypot(self.verts[..., 0], self.verts[..., 1]) * inside, initial=0.0))
        if full_container or not self.pos.size:
            top = self.height_m
        else:
            placed = (self.t >= self.sleeper_t[0] if self.sleeper_y is not None
                      and len(self.sleeper_t) else np.arange(len(self.t)) == len(self.t) - 1)
            top = min(float(np.nanmax(self.pos[placed][..., 1])) + r_max, self.height_m)
            if self.sleeper_y is not None and len(self.sleeper_y):
                top = max(top, float(np.nanmax(self.sleeper_y)) + self.sleeper_h)
        top = max(top, 0.25 * self.width_m)
        margin = 0.04 * max(self.width_m, top)
        self.xlim = (-margin, self.width_m + margin)
        self.ylim = (-margin, top + margin)
        title_px = 40
        aspect = (self.ylim[1] - self.ylim[0]) / (self.xlim[1] - self.xlim[0])
        self.w_px = width_px - width_px % 2
        legend_px = min(110, self.w_px // 4) if self.legend is not None else 0  # a colour bar
        self.h_px = int(round((self.w_px - legend_px) * aspect)) + title_px
        self.h_px += self.h_px % 2
        dpi = 100.0
        self.fig = Figure(figsize=(self.w_px / dpi, self.h_px / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(self.fig)
        frac = 1.0 - legend_px / self.w_px
        self.ax = self.fig.add_axes((0.0, 0.0, frac, 1.0 - title_px / self.h_px))
        if self.legend is not None:
            label, ticks = self.legend
            cax = self.fig.add_axes((frac + 0.02 * (1 - frac), 0.1, 0.18 * (1 - frac), 0.7))
            bar = self.fig.colorbar(matplotlib.cm.ScalarMappable(norm=self.norm, cmap=self.cmap),
                                    cax=cax, ticks=ticks)
            bar.set_label(label, fontsize=8)
            bar.ax.tick_params(labelsize=7)
        ax = self.ax
        ax.set_xlim(*self.xlim)
        ax.set_ylim(*self.ylim)
        ax.set_aspect("equal", adjustable="box")
        ax.set_axis_off()
        ax.plot([0, self.width_m], [0, 0], color="0.2", lw=2)
        ax.plot([self.width_m, self.width_m], [0, self.height_m], color="0.2", lw=2)
        ax.plot([0, 0], [0, self.height_m], color="tab:blue", lw=1, ls="--")
        self.grains = PolyCollection([], closed=True, edgecolors="0.25", linewidths=0.5, facecolors="tan")
        ax.add_collection(self.grains)
        self.contact_lines = LineCollection([], colors="tab:red", linewidths=0.6)
        ax.add_collection(self.contact_lines)
        self.sleeper = Rectangle((0, 0), self.sleeper_w, self.sleeper_h, color="tab:orange", visible=False)
        ax.add_patch(self.sleeper)
        self.title = self.fig.text(0.01, 1.0 - 0.5 * title_px / self.h_px, "", va="center", ha="left", fontsize=11)

    def outlines(self, k: int) -> list[np.ndarray]:
        p = self.pos[k]
        c = np.cos(self.angle[k])[:, None]
        s = np.sin(self.angle[k])[:, None]
        vx, vy = self.verts[..., 0], self.verts[..., 1]
        x = p[:, 0:1] + c * vx - s * vy
        y = p[:, 1:2] + s * vx + c * vy
        return [np.stack([x[i, : n], y[i, : n]], axis=-1) for i, n in enumerate(self.nverts)]

    def draw(self, k: int) -> np.ndarray:
        t = float(self.t[k])
        self.grains.set_verts(self.outlines(k))
        if self.values is not None and self.cmap is not None:
            self.grains.set_facecolor(self.cmap(self.norm(self.values[k])))
        if self.sleeper_y is not None and len(self.sleeper_t):  # drawn once it is placed
            j = int(np.clip(np.searchsorted(self.sleeper_t, t, side="right") - 1, 0, len(self.sleeper_t) - 1))
            self.sleeper.set_xy((0.0, float(self.sleeper_y[j])))
            self.sleeper.set_visible(bool(t >= self.sleeper_t[0]))
        if self.contact_segments is not None and len(self.contact_t):
            j = int(np.clip(np.searchsorted(self.contact_t, t, side="right") - 1, 0, len(self.contact_t) - 1))
            self.contact_lines.set_segments(list(self.contact_segments[j]))
        h = None
        if self.settle_t is not None and len(self.settle_t) and self.settle_t[0] <= t <= self.settle_t[-1]:
            h = float(np.interp(t, self.settle_t, self.settle_h))
        self.title.set_text(frame_title(self.name, t, self.frequency, h))
        self.canvas.draw()
        image = np.asarray(self.canvas.buffer_rgba())[..., :3]
        return np.ascontiguousarray(image[: self.h_px - self.h_px % 2, : self.w_px - self.w_px % 2])


def _frames(drawer: FrameDrawer, indices: np.ndarray, progress: _Progress) -> Iterator[np.ndarray]:
    for k in indices:
        yield drawer.draw(int(k))
        progress.update()


def render(run_path: Path, output: Path, *, fps: float = 30.0, every: int = 1, width: int = 960,
           color: str = "residual", max_frames: int | None = None, contacts: bool = False,
           full_container: bool = False) -> list[Path]:
    """Draw the frames of ``run_path`` into ``output`` (a folder of PNGs or an .mp4); return the files written."""
    from analysis.io import RecordingReadError, load_run

    try:
        run = load_run(run_path)
    except FileNotFoundError as exc:
        raise UserError(str(exc)) from exc
    except RecordingReadError as exc:
        raise UserError(str(exc)) from exc
    if PATH_POSE not in run.entities():
        raise UserError(f"recording '{run_path}' has no grain frames (/grains/pose) to draw")
    try:
        run.geometry()
        run.grain_shapes()
    except KeyError as exc:
        raise UserError(f"recording '{run_path}' has no static geometry: {exc}") from exc

    drawer = FrameDrawer(run, width, color, contacts, full_container)
    indices = frame_indices(len(drawer.t), every, max_frames)
    if len(indices) == 0:
        raise UserError(f"recording '{run_path}' has no frames to draw")
    progress = _Progress(len(indices), f"render {run_path.name}")
    written: list[Path] = []
    try:
        if output.suffix.lower() == ".mp4":
            import imageio.v2 as imageio

            writer = imageio.get_writer(
                str(output), format="FFMPEG", fps=fps, codec="libx264", pixelformat="yuv420p",
                macro_block_size=2, ffmpeg_log_level="error",
            )
            try:
                for image in _frames(drawer, indices, progress):
                    writer.append_data(image)
            finally:
                writer.close()
            written.append(output)
        else:
            import matplotlib.image

            output.mkdir(parents=True, exist_ok=True)
            for n, image in enumerate(_frames(drawer, indices, progress)):
                target = output / f"frame_{n:05d}.png"
                matplotlib.image.imsave(target, image)
                written.append(target)
    finally:
        progress.close()
    return written


def main(args: argparse.Namespace) -> int:
    run_path = Path(args.run)
    output = Path(args.output)
    if not run_path.exists():
        raise UserError(f"recording '{run_path}' does not exist")
    if args.every < 1:
        raise UserError(f"--every {args.every}: must be at least 1")
    if args.max_frames is not None and args.max_frames < 1:
        raise UserError(f"--max-frames {args.max_frames}: must be at least 1")
    if not args.fps > 0:
        raise UserError(f"--fps {args.fps}: must be positive")
    if args.width < 64:
        raise UserError(f"--width {args.width}: must be at least 64 pixels")
    suffix = output.suffix.lower()
    if suffix in _VIDEO_SUFFIXES and suffix != ".mp4":
        raise UserError(f"output '{output}': only .mp4 videos are written (or give a folder for PNG frames)")
    if suffix == ".mp4" and not output.parent.exists():
        raise UserError(f"output '{output}': folder '{output.parent}' does not exist")
    if suffix != ".mp4" and output.exists() and not output.is_dir():
        raise UserError(f"output '{output}' exists and is not a folder")
    written = render(
        run_path, output, fps=args.fps, every=args.every, width=args.width,
        color=args.color, max_frames=args.max_frames, contacts=args.contacts,
        full_container=args.full_container,
    )
    where = output if suffix == ".mp4" else f"{output}/ ({len(written)} PNG frames)"
    print(f"wrote {where}", file=sys.stderr)
    return 0
