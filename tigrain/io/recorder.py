"""The :class:`Recorder` a run logs into: the only engine-side writer of ``rerun`` data.

The engine hands numpy snapshots (SI units) to a :class:`Recorder`, which writes them to one
``.rrd`` file following the recording contract (``docs/recording.md``; the names are
:mod:`tigrain.io.schema`'s) and, optionally, streams the same data to a live viewer. The
reader lives in ``analysis/io.py``.

Conventions used throughout (also in ``docs/recording.md``):

* ``time``: duration timeline, seconds since the load started, stored by Rerun as integer
  nanoseconds (times are rounded to the nearest ns). Deposition and static-load phases are
  on the same timeline at negative times.
* ``cycle``: sequence timeline, loading-cycle index ``n = 1, 2, ...``.
* Exact float64 values travel as ``rr.AnyValues`` built from explicit ``pyarrow`` arrays
  (:mod:`tigrain.io.values`). The drawn layers (``/world/**`` but the walls: outlines, contact
  network, sleeper box, openings' points) are float32, computed from the exact data by
  :class:`tigrain.io.drawing.Drawing`: always streamed to a live viewer, written into the
  file only with ``drawn=True`` (``record.drawn``); ``tigrain view`` draws them for a file
  without them.
"""

from __future__ import annotations

import atexit
import os
import threading
import time as _time
import uuid
import warnings
from collections.abc import Mapping
from types import TracebackType
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb

from ..errors import RecordingError
from .rrd import RrdFile, rrd_messages
from .drawing import Drawing, sleeper_size
from .schema import (APPLICATION_ID, ENTITY_DOCS, EXIT_WITHOUT_CLOSE_REASON, PATH_FIELDS,
                     PATH_LOG, PATH_OPENINGS, PATH_OPENINGS_DRAWN, PATH_PAIRS, PATH_POSE,
                     PATH_SCENE, PATH_SHAPE, PATH_SLEEPER, PATH_STATUS, PATH_WALLS,
                     PATH_WORLD, PROPERTY_OK, PROPERTY_PROVENANCE, PROPERTY_SCENE,
                     PROPERTY_SCHEMA, PROPERTY_STOP_REASON, PROPERTY_VERSION,
                     RESERVED_PROPERTIES, TIMELINE_CYCLE, TIMELINE_TIME)
from .stop import StopSignal
from .style import COLOR_SYMMETRY, COLOR_WALL, dashed_segments, make_blueprint
from .values import entity_path, flatten_scene, seconds_to_ns, time_column, typed_values
from .viewer import VIEWER_PORT, grpc_address, has_display, port_is_open

__all__ = ["Recorder"]


class Recorder:
    """Writes one run to a Rerun ``.rrd`` file (and optionally a live viewer).

    Parameters
    ----------
    path:
        Output ``.rrd`` file; checked before anything is written (:func:`check_output_path`).
    scene:
        The resolved scene as a flat mapping ``{"grains.count": 175, "load.frequency": 30.0, ...}``
        (nested mappings are flattened with dots). Values: int, float, bool, str, list of numbers
        or strings, or None.
    scene_toml:
        Text of the resolved scene file, stored verbatim in ``/scene``.
    version:
        tigrain package version (property ``tigrain_version``).
    schema_version:
        Recording schema version (property ``schema_version``).
    provenance:
        What made the run (property ``provenance``: the code's commit, library versions,
        machine; :func:`tigrain.io.provenance.provenance`), flat typed values; None: not
        written.
    recording_id:
        Given (e.g. a resumed run) or a new uuid4 string.
    spawn:
        Also stream to a newly spawned native viewer (warns and skips when there is no display).
    connect:
        Also stream to a running viewer at this URL, e.g. ``"rerun+http://127.0.0.1:9876/proxy"``.
    flush_interval_s:
        The ``log_*`` calls flush the file at least this often (wall clock, seconds).
    drawn:
        Also write the drawn layers into the file (``/world/grains``, ``/world/contacts``,
        the sleeper's box, ``/world/openings``), so that ``rerun FILE`` shows the grains
        without ``tigrain view``; they are float32 copies of the exact data, about half the
        file. A live viewer always gets them.
    append_after:
        Continue the recording already at ``path`` instead of starting a new file: keep its
        first ``append_after`` bytes (the length :meth:`flush` returned at a checkpoint, a
        message boundary), drop the rest, and append this stream's messages to it. The file
        stays one Rerun stream; give the ``recording_id`` it was written with.

    The file and the viewer get separate Rerun streams with the same ids, so a missing or slow
    viewer can never block or break the file.

    The file is written by this class from Rerun's encoded bytes: one RRD stream, its header
    and then messages, without Rerun's optional footer (readers decode it message by message,
    as a file of a killed run). ``close(ok=True)`` then rewrites a file of up to
    :data:`FOOTER_MAX_BYTES` once with the footer (:meth:`add_footer`: same data, renamed
    over the original, skipped when there is no room for the copy). When the file cannot be
    written (a full disk, a file size limit), the flush cuts it back to the last complete
    flush, appends the reason when there is room, closes the recorder and raises
    :class:`RecordingError`.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        scene: Mapping[str, Any],
        scene_toml: str,
        version: str,
        schema_version: int,
        recording_id: str | None = None,
        spawn: bool = False,
        connect: str | None = None,
        flush_interval_s: float = 2.0,
        append_after: int | None = None,
        provenance: Mapping[str, Any] | None = None,
        drawn: bool = False,
    ):
        self._rrd = RrdFile(path, append_after)
        self.path = self._rrd.path
        if spawn and connect:
            raise RecordingError("Recorder: give either spawn=True or connect=URL, not both")
        if connect:
            grpc_address(connect)  # a malformed URL is a mistake to report before the run
        if not (flush_interval_s > 0):
            raise RecordingError(f"Recorder: flush_interval_s = {flush_interval_s!r}: must be > 0 seconds")
        self.scene: dict[str, Any] = flatten_scene(scene)
        scene_values = typed_values(self.scene)  # validates before the file is created
        self.recording_id = str(recording_id) if recording_id is not None else str(uuid.uuid4())
        self.schema_version = int(schema_version)
        self.version = str(version)
        self.provenance = dict(provenance) if provenance is not None else None
        prov_values = typed_values(self.provenance) if self.provenance is not None else None
        self.flush_interval_s = float(flush_interval_s)
        self.start_time_ns = _time.time_ns()  # recording.start_time (kept by a continued run)

        self._closed = False
        self._lock = threading.RLock()
        self.drawn = bool(drawn)
        self._n_grains: int | None = None
        self._drawing: Drawing | None = None
        self._value_range: tuple[float, float] | None = None  # a continued run's, until drawn
        self._latest_t: float | None = None
        self._documented: set[str] = set()
        self._viewer_failed = False

        blueprint = make_blueprint()
        self._file = rr.RecordingStream(APPLICATION_ID, recording_id=self.recording_id)
        # The file is written here, from Rerun's encoded bytes, not by Rerun's file sink: so a
        # write error is an exception here (the sink logs it and later flushes hang), and the
        # length of the file at each flush is known exactly (checkpoints, resume).
        self._binary = self._file.binary_stream()
        self._rrd.open()
        if self._rrd.is_new:
            self._file.send_blueprint(blueprint, make_active=False, make_default=True)
        self._streams: list[rr.RecordingStream] = [self._file]
        self._viewer: rr.RecordingStream | None = None
        if spawn or connect:
            self._viewer = self._open_viewer(spawn, connect, blueprint)
            if self._viewer is not None:
                self._streams.append(self._viewer)
        #: The streams that get the drawn layers.
        self._drawn_streams = [rec for rec in self._streams if rec is not self._file or self.drawn]

        # Identity and scene.
        name = self.scene.get("name")
        if isinstance(name, str) and name:
            for rec in self._streams:
                rec.send_recording_name(name)
        for rec in self._streams:
            rec.send_recording_start_time_nanos(self.start_time_ns)
        self._send_property(PROPERTY_SCENE, scene_values)
        self._send_property(PROPERTY_VERSION, typed_values({"value": self.version}))
        self._send_property(PROPERTY_SCHEMA, typed_values({"value": self.schema_version}))
        if prov_values is not None:
            self._send_property(PROPERTY_PROVENANCE, prov_values)
        self._log_static(
            PATH_SCENE,
            rr.TextDocument(scene_toml, media_type=rr.MediaType.TEXT),
            typed_values(self.scene),
        )
        # Rerun's 2D views draw y downwards; this view-only flip shows the layer upright.
        # The data below these entities stay in physical coordinates (y up).
        self._log_static(PATH_WORLD, rr.Transform3D(scale=[1.0, -1.0, 1.0]))
        self._last_flush = _time.monotonic()
        try:
            self.flush(pin=True)
        except RecordingError:
            if append_after is None:
                self.path.unlink(missing_ok=True)  # nothing of the run is in it yet
            raise
        # A program that ends without close() (sys.exit outside the context manager, a
        # forgotten close) still says so in the file. Runs before Rerun's own exit hook.
        atexit.register(self._close_at_exit)

    def _close_at_exit(self) -> None:
        self.close(EXIT_WITHOUT_CLOSE_REASON, ok=False)

    # ---------------------------------------------------------------- streams

    def _open_viewer(self, spawn: bool, connect: str | None, blueprint: rrb.Blueprint) -> rr.RecordingStream | None:
        """A second stream to a live viewer, or None (with a warning) when none can be reached.

        The viewer's port is probed first: Rerun's gRPC sink blocks for about 5 s when nothing
        listens, which must not delay a run.
        """
        viewer = rr.RecordingStream(APPLICATION_ID, recording_id=self.recording_id)
        try:
            if spawn:
                if not has_display():
                    warnings.warn(
                        "Recorder(spawn=True): no display (DISPLAY/WAYLAND_DISPLAY unset), so no viewer is spawned; "
                        f"the run is still written to '{self.path}' (open it later with `tigrain view` or `rerun FILE`)",
                        RuntimeWarning,
                        stacklevel=3,
                    )
                    return None
                rr.spawn(port=VIEWER_PORT, connect=False, hide_welcome_screen=True, recording=viewer)
                url = f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy"
            else:
                url = str(connect)
            host, port = grpc_address(url)
            if not port_is_open(host, port):
                warnings.warn(
                    f"Recorder: no viewer listens at {url}; writing the file '{self.path}' only",
                    RuntimeWarning,
                    stacklevel=3,
                )
                return None
            viewer.set_sinks(rr.GrpcSink(url))
            viewer.send_blueprint(blueprint, make_active=True, make_default=True)
        except Exception as exc:  # a viewer is optional: never stop a run for it
            warnings.warn(f"Recorder: cannot stream to a viewer ({exc}); writing the file only", RuntimeWarning, stacklevel=3)
            return None
        return viewer

    def _send_property(self, name: str, values: rr.AnyValues) -> None:
        for rec in self._streams:
            rec.send_property(name, values)

    def _log_static(self, path: str, *entities: Any) -> None:
        for rec in self._streams:
            rec.log(path, *entities, static=True, strict=True)

    def _log_at(self, path: str, t_ns: int, *entities: Any, streams: list[rr.RecordingStream] | None = None) -> None:
        for rec in self._streams if streams is None else streams:
            rec.set_time(TIMELINE_TIME, duration=np.timedelta64(int(t_ns), "ns"))
            rec.log(path, *entities, strict=True)

    def _send_columns(self, path: str, indexes: list[Any], columns: Any,
                      streams: list[rr.RecordingStream] | None = None) -> None:
        for rec in self._streams if streams is None else streams:
            rec.send_columns(path, indexes=indexes, columns=columns, strict=True)

    def _check_open(self) -> None:
        if self._closed:
            raise RecordingError(f"recording '{self.path}' is already closed")

    def _seen_time(self, t_max: float) -> None:
        if self._latest_t is None or t_max > self._latest_t:
            self._latest_t = float(t_max)

    def _maybe_flush(self) -> None:
        if _time.monotonic() - self._last_flush >= self.flush_interval_s:
            self.flush()

    def _document(self, path: str, units: Mapping[str, str] | None) -> None:
        """Write the static unit/description of a scalar entity the first time it is logged."""
        if path in self._documented:
            return
        unit, description = ENTITY_DOCS.get(path, ("", ""))
        if units and path in units:
            unit = units[path]
        label = path.rsplit("/", 1)[-1] + (f" [{unit}]" if unit and unit != "1" else "")
        self._log_static(
            path,
            rr.SeriesLines(names=label),
            typed_values({"unit": unit, "description": description}),
        )
        self._documented.add(path)

    # ---------------------------------------------------------------- geometry

    def log_geometry_static(
        self,
        grain_vertices: np.ndarray,
        grain_nverts: np.ndarray,
        container_width: float,
        container_height: float,
        sleeper_width: float | None = None,
        sleeper_height: float | None = None,
    ) -> None:
        """Write the static geometry: walls, grain shapes and the sleeper's size.

        Parameters
        ----------
        grain_vertices:
            (N, V, 2) float64, body-frame vertices (centroid at the origin), counter-clockwise,
            padded after ``grain_nverts[i]`` entries.
        grain_nverts:
            (N,) int, vertex count per grain (3 <= nverts <= V).
        container_width, container_height:
            m; the container spans x in [0, width] (x = 0 is the symmetry plane), floor at y = 0.
        sleeper_width, sleeper_height:
            m; the sleeper spans x in [0, width]. Default: container width, 5 % of the height
            (drawing only).
        """
        with self._lock:
            self._check_open()
            verts = np.asarray(grain_vertices, dtype=np.float64)
            nv = np.asarray(grain_nverts).astype(np.int64)
            if verts.ndim != 3 or verts.shape[2] != 2:
                raise ValueError(f"grain_vertices: expected shape (N, V, 2), got {verts.shape}")
            if nv.shape != (verts.shape[0],):
                raise ValueError(f"grain_nverts: expected shape ({verts.shape[0]},), got {nv.shape}")
            if nv.size and (nv.min() < 3 or nv.max() > verts.shape[1]):
                raise ValueError(f"grain_nverts: values must lie in [3, {verts.shape[1]}], got [{nv.min()}, {nv.max()}]")
            self._n_grains = int(verts.shape[0])
            width = float(container_width)
            height = float(container_height)
            sw, sh = sleeper_size(width, height, sleeper_width, sleeper_height)
            self._drawing = Drawing(verts, nv, (sw, sh))
            self._drawing.value_range = self._value_range

            strips = [np.array([[0.0, 0.0], [width, 0.0]]), np.array([[width, 0.0], [width, height]])]
            colors = [COLOR_WALL, COLOR_WALL]
            labels = ["floor", "side wall"]
            for dash in dashed_segments((0.0, 0.0), (0.0, height)):
                strips.append(dash)
                colors.append(COLOR_SYMMETRY)
                labels.append("symmetry plane")
            self._log_static(
                PATH_WALLS,
                rr.LineStrips2D(strips, colors=colors, labels=labels, show_labels=False),
                # named "width"/"height": a component named like a scene key with its dot
                # made "_" ("container_width") breaks the viewer's merged schema
                typed_values({"width": width, "height": height}),
            )
            if sleeper_width is not None or sleeper_height is not None:
                self._log_static(
                    PATH_SLEEPER,
                    typed_values(
                        {
                            "width": sw,
                            "height": sh,
                            "width_given": sleeper_width is not None,
                            "height_given": sleeper_height is not None,
                        }
                    ),
                )
            compact = np.concatenate([verts[i, : nv[i]] for i in range(len(nv))]) if nv.size else np.zeros((0, 2))
            shape = rr.AnyValues()
            shape.with_component_from_data("vertices", pa.array(compact.ravel(), pa.float64()))
            shape.with_component_from_data("counts", pa.array(nv, pa.int64()))
            shape.with_component_from_data("capacity", pa.array([verts.shape[1]], pa.int64()))
            self._log_static(PATH_SHAPE, shape)
            self.flush(pin=True)  # once per run: a file cut off later still has the geometry

    # ---------------------------------------------------------------- frames

    def log_frame(
        self,
        t: float,
        grain_pos: np.ndarray,
        grain_angle: np.ndarray,
        sleeper_y: float | None = None,
        grain_value: np.ndarray | None = None,
        contact_pairs: np.ndarray | None = None,
        grain_contact_count: np.ndarray | None = None,
    ) -> None:
        """Write one geometry frame at time ``t`` (s).

        Parameters
        ----------
        grain_pos:
            (N, 2) float64, centroid positions, m.
        grain_angle:
            (N,) float64, orientation, rad (counter-clockwise).
        sleeper_y:
            m, height of the sleeper's bottom face (``/world/sleeper`` ``y``).
        grain_value:
            (N,) float64, a per-grain value to colour by (e.g. residual displacement, m); the
            colour range grows to cover every value seen so far.
        contact_pairs:
            (M, 2) int, the frame's contacts (``/contacts/pairs``): grain ids ``0..N-1``,
            boundaries ``N + k``; the grain-grain ones are drawn centroid to centroid, and
            they give the contacts per grain.
        grain_contact_count:
            (N,) int, contacts per grain, recorded when given (with ``contact_pairs`` it is
            derived from them instead, :func:`tigrain.io.fields.contact_counts`); colours
            the grains when ``grain_value`` is None.
        """
        with self._lock:
            self._check_open()
            if self._drawing is None:
                raise RecordingError("log_frame before log_geometry_static: the grain shapes are needed to draw outlines")
            n = self._n_grains
            pos = np.asarray(grain_pos, dtype=np.float64)
            ang = np.asarray(grain_angle, dtype=np.float64)
            if pos.shape != (n, 2):
                raise ValueError(f"grain_pos: expected shape ({n}, 2), got {pos.shape}")
            if ang.shape != (n,):
                raise ValueError(f"grain_angle: expected shape ({n},), got {ang.shape}")
            value = None if grain_value is None else np.asarray(grain_value, dtype=np.float64)
            if value is not None and value.shape != (n,):
                raise ValueError(f"grain_value: expected shape ({n},), got {value.shape}")
            count = None if grain_contact_count is None else np.asarray(grain_contact_count).astype(np.int64)
            if count is not None and count.shape != (n,):
                raise ValueError(f"grain_contact_count: expected shape ({n},), got {count.shape}")
            pairs = None
            if contact_pairs is not None:
                pairs = np.asarray(contact_pairs)
                if not np.issubdtype(pairs.dtype, np.integer) or pairs.ndim != 2 or pairs.shape[1] != 2:
                    raise ValueError(f"contact_pairs: expected (M, 2) integers, got {pairs.dtype} {pairs.shape}")
                if pairs.size and (pairs.min() < 0 or pairs.max() >= n + 4):
                    raise ValueError(f"contact_pairs: ids must lie in [0, {n + 4}) (grains, then the four boundaries)")
                pairs = pairs.astype(np.int32)
                count = None  # derived from the pairs
            t_ns = int(seconds_to_ns(t))
            self._seen_time(float(t))

            pose = rr.AnyValues()
            pose.with_component_from_data("x", pa.array(pos[:, 0], pa.float64()))
            pose.with_component_from_data("y", pa.array(pos[:, 1], pa.float64()))
            pose.with_component_from_data("angle", pa.array(ang, pa.float64()))
            if value is not None:
                pose.with_component_from_data("value", pa.array(value, pa.float64()))
            if count is not None:
                pose.with_component_from_data("contact_count", pa.array(count, pa.int32()))
            self._log_at(PATH_POSE, t_ns, pose)
            if pairs is not None:
                self._log_at(PATH_PAIRS, t_ns, rr.AnyValues(i=pa.array(pairs[:, 0], pa.int32()),
                                                            j=pa.array(pairs[:, 1], pa.int32())))
            if sleeper_y is not None:
                self._log_at(PATH_SLEEPER, t_ns, rr.AnyValues(y=pa.array([float(sleeper_y)], pa.float64())))
            if self._drawn_streams:
                for path, archetypes in self._drawing.frame(pos, ang, sleeper_y, value, pairs, count):
                    self._log_at(path, t_ns, *archetypes, streams=self._drawn_streams)
            self._maybe_flush()

    # ---------------------------------------------------------------- scalars

    def log_series(self, t: np.ndarray, series: Mapping[str, np.ndarray], units: Mapping[str, str] | None = None) -> None:
        """Append scalar samples on ``time``.

        Parameters
        ----------
        t:
            (S,) float64, sample times, s (negative before the load starts).
        series:
            ``{entity_path: (S,) values}``, e.g. ``"/sleeper/settlement"`` (m), ``"/sleeper/force"``
            (N), ``"/sleeper/acceleration"`` (m/s2, up positive), ``"/contacts/count"``. Values are
            stored as float64 exactly. Call repeatedly with consecutive chunks.
        units:
            Optional ``{entity_path: unit}`` for paths not in :data:`ENTITY_DOCS`.
        """
        with self._lock:
            self._check_open()
            tt = np.atleast_1d(np.asarray(t, dtype=np.float64))
            if tt.ndim != 1:
                raise ValueError(f"log_series: t must be 1-D, got shape {tt.shape}")
            if tt.size == 0:
                return
            self._send_scalars("log_series", [time_column(tt)], tt.shape, series, units)
            self._seen_time(float(tt.max()))
            self._maybe_flush()

    def _send_scalars(self, caller: str, index: list[Any], shape: tuple[int, ...],
                      series: Mapping[str, np.ndarray], units: Mapping[str, str] | None) -> None:
        """One column chunk of float64 scalars an entity, each of the index's ``shape``."""
        for path, values in series.items():
            path = entity_path(path)
            v = np.atleast_1d(np.asarray(values, dtype=np.float64))
            if v.shape != shape:
                raise ValueError(f"{caller}: '{path}' has shape {v.shape}, the index has {shape}")
            self._document(path, units)
            self._send_columns(path, index, rr.Scalars.columns(scalars=v))

    def log_cycles(self, n: np.ndarray, series: Mapping[str, np.ndarray], units: Mapping[str, str] | None = None) -> None:
        """Append per-cycle scalars on the ``cycle`` sequence timeline.

        Parameters
        ----------
        n:
            (C,) int, cycle indices 1, 2, ...
        series:
            ``{entity_path: (C,) values}``, e.g. ``"/cycles/settlement"`` (m),
            ``"/cycles/permanent_contacts"``, ``"/cycles/peak_acceleration"`` (g).
        """
        with self._lock:
            self._check_open()
            nn = np.atleast_1d(np.asarray(n))
            if nn.size == 0:
                return
            if not np.issubdtype(nn.dtype, np.integer):
                if not np.all(nn == np.rint(nn)):
                    raise ValueError("log_cycles: n must hold integers")
            index = [rr.TimeColumn(TIMELINE_CYCLE, sequence=nn.astype(np.int64))]
            self._send_scalars("log_cycles", index, nn.shape, series, units)
            self._maybe_flush()

    # ---------------------------------------------------------------- events

    def log_openings(self, t: np.ndarray, pos: np.ndarray, pairs: np.ndarray) -> None:
        """Record contact openings at ``/contacts/openings``, one row per distinct time.

        Parameters
        ----------
        t:
            (E,) float64, opening times, s.
        pos:
            (E, 2) float64, contact points, m (kept exactly as components ``x``, ``y``).
        pairs:
            (E, 2) int, the two bodies (``i``, ``j``): grain ids ``0..N-1``, boundaries ``N + k``
            with k = 0 floor, 1 side wall, 2 symmetry plane, 3 sleeper.
        """
        with self._lock:
            self._check_open()
            tt = np.atleast_1d(np.asarray(t, dtype=np.float64))
            p = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
            ij = np.asarray(pairs).astype(np.int64).reshape(-1, 2)
            if not (len(tt) == len(p) == len(ij)):
                raise ValueError(f"log_openings: t {tt.shape}, pos {p.shape}, pairs {ij.shape} differ in length")
            if tt.size == 0:
                return
            ns = seconds_to_ns(tt)
            order = np.argsort(ns, kind="stable")
            ns, p, ij = ns[order], p[order], ij[order]
            times, lengths = np.unique(ns, return_counts=True)
            index = [rr.TimeColumn(TIMELINE_TIME, duration=times.astype("timedelta64[ns]"))]
            exact = rr.AnyValues.columns(
                x=pa.array(p[:, 0], pa.float64()),
                y=pa.array(p[:, 1], pa.float64()),
                i=pa.array(ij[:, 0], pa.int32()),
                j=pa.array(ij[:, 1], pa.int32()),
            ).partition(lengths)
            self._send_columns(PATH_OPENINGS, index, list(exact))
            if self._drawn_streams and self._drawing is not None:
                self._send_columns(PATH_OPENINGS_DRAWN, index, self._drawing.openings(p, ij, lengths),
                                   streams=self._drawn_streams)
            self._seen_time(float(tt.max()))
            self._maybe_flush()

    def log_field(self, name: str, values_2d: np.ndarray, extent: tuple[float, float, float, float], t: float | None = None, unit: str = "") -> None:
        """Write a gridded field (e.g. coordination number) under ``/fields/<name>``.

        Parameters
        ----------
        name:
            ``"coordination"`` or a full path ``"/fields/coordination"``.
        values_2d:
            (ny, nx) float64; row 0 is the bottom row (y = ymin), as matplotlib ``origin="lower"``.
        extent:
            (xmin, xmax, ymin, ymax), m.
        t:
            Time, s; None writes the field as static.
        unit:
            Unit of the values.
        """
        with self._lock:
            self._check_open()
            path = entity_path(name if name.startswith("/") else f"{PATH_FIELDS}/{name}")
            v = np.asarray(values_2d, dtype=np.float64)
            if v.ndim != 2:
                raise ValueError(f"log_field: values_2d must be 2-D, got shape {v.shape}")
            ext = np.asarray(extent, dtype=np.float64).ravel()
            if ext.shape != (4,):
                raise ValueError(f"log_field: extent must be (xmin, xmax, ymin, ymax), got {extent!r}")
            exact = rr.AnyValues()
            exact.with_component_from_data("values", pa.array(v.ravel(), pa.float64()))
            exact.with_component_from_data("shape", pa.array(list(v.shape), pa.int64()))
            exact.with_component_from_data("extent", pa.array(ext, pa.float64()))
            exact.with_component_from_data("unit", pa.array([unit], pa.string()))
            tensor = rr.Tensor(v[::-1], dim_names=["y (top row = ymax)", "x"])
            if t is None:
                self._log_static(path, tensor, exact)
            else:
                self._seen_time(float(t))
                self._log_at(path, int(seconds_to_ns(t)), tensor, exact)
            self._maybe_flush()

    def log_text(self, text: str, level: str = "INFO", t: float | None = None) -> None:
        """Append a message to ``/log`` (TextLog) at time ``t`` (s) or the latest time logged so far.

        Every message also carries Rerun's wall-clock ``log_time``.
        """
        with self._lock:
            self._check_open()
            at = t if t is not None else self._latest_t
            for rec in self._streams:
                rec.reset_time()
                if at is not None:
                    rec.set_time(TIMELINE_TIME, duration=np.timedelta64(int(seconds_to_ns(at)), "ns"))
                rec.log(PATH_LOG, rr.TextLog(str(text), level=str(level)), strict=True)
            self._maybe_flush()

    def set_provenance(self, provenance: Mapping[str, Any]) -> None:
        """Write the property ``provenance`` again, e.g. once the Taichi backend in use is
        known (a static property: the last write is the one read)."""
        with self._lock:
            self._check_open()
            values = typed_values(dict(provenance))
            self.provenance = dict(provenance)
            self._send_property(PROPERTY_PROVENANCE, values)
            self._maybe_flush()

    def set_property(self, name: str, value: Any) -> None:
        """Add a run summary property ``name`` (component ``value``), e.g. final settlement, m."""
        with self._lock:
            self._check_open()
            if name in RESERVED_PROPERTIES:
                raise RecordingError(f"set_property: '{name}' is reserved by the recorder")
            self._send_property(name, typed_values({"value": value}))
            self._maybe_flush()

    # ---------------------------------------------------------------- lifetime

    def flush(self, pin: bool = False) -> int:
        """Write everything logged so far to the file (blocking); start a flush of the viewer stream.

        Returns the file's length in bytes after the flush: it ends there at a message boundary,
        so its first that many bytes are a readable recording of everything logged so far.
        ``pin=True`` promises that the file keeps those bytes (a checkpoint refers to them).
        Raises :class:`RecordingError` (after cutting the file back to a flush boundary and
        closing the recorder) when the file cannot be written.
        """
        with self._lock:
            if self._closed:
                return self._rrd.size
            try:
                self._rrd.append(self._binary.read(flush=True))
            except (OSError, RuntimeError) as exc:
                self._write_failed(exc)
            self._flushed_t = self._latest_t
            self._rrd.mark(self._flushed_t, pin)
            if self._viewer is not None:
                try:
                    self._viewer.flush(timeout_sec=0.0)
                except Exception as exc:  # viewer trouble must never stop a run
                    if not self._viewer_failed:
                        warnings.warn(f"Recorder: viewer stream failed ({exc}); the file is unaffected", RuntimeWarning, stacklevel=2)
                    self._viewer_failed = True
            self._last_flush = _time.monotonic()
            return self._rrd.size

    @property
    def size(self) -> int:
        """Length of the file in bytes at the last complete flush."""
        return self._rrd.size

    def _write_failed(self, exc: BaseException) -> None:
        """The file cannot be written: keep it readable, say why when possible, close, raise."""
        cause = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        if not isinstance(exc, OSError):
            cause = f"Rerun's file writer stopped: {cause}"
        self._closed = True
        atexit.unregister(self._close_at_exit)
        try:
            self._file.disconnect()
        except Exception:
            pass
        reason = f"error: RecordingError: cannot write the recording ({cause})"
        said, t = self._rrd.fail(lambda: self._reason_messages(reason),
                                 getattr(self, "_flushed_t", None))
        if self._viewer is not None:
            try:
                self._viewer.disconnect()
            except Exception:
                pass
        where = f"up to t = {t:.6g} s" if t is not None else "up to an earlier flush"
        raise RecordingError(
            f"cannot write recording '{self.path}': {cause} (a full disk or a file size limit?); the run "
            f"stopped; the recording keeps what was written {where}"
            + (" and says why it stopped" if said else " (no room was left to write why it stopped)")
        ) from None

    def _reason_messages(self, reason: str) -> bytes:
        """The encoded ``/run/status`` and stop properties of a run that stopped for ``reason``,
        as messages to append to this file."""
        rec = rr.RecordingStream(APPLICATION_ID, recording_id=self.recording_id)
        stream = rec.binary_stream()
        rec.send_recording_start_time_nanos(self.start_time_ns)  # not this stream's own
        for entity, values in self._status_messages(reason, False):
            if entity is None:
                rec.send_property(*values)
            else:
                rec.log(entity, *values, static=True, strict=True)
        blob = stream.read(flush=True)
        rec.disconnect()
        return rrd_messages(blob, self._rrd.header)

    @staticmethod
    def _status_messages(reason: str, ok: bool) -> list[tuple[str | None, tuple[Any, ...]]]:
        doc = f"# Run stopped\n\n- reason: {reason}\n- ok: {ok}\n"
        return [
            (PATH_STATUS, (rr.TextDocument(doc, media_type=rr.MediaType.MARKDOWN),
                           typed_values({"reason": reason, "ok": ok}))),
            (None, (PROPERTY_STOP_REASON, typed_values({"value": reason}))),
            (None, (PROPERTY_OK, typed_values({"value": ok}))),
        ]

    def state(self) -> dict[str, Any]:
        """What a continued recording needs to draw and log as this one would (JSON-able)."""
        return {"latest_t": self._latest_t, "start_time_ns": self.start_time_ns,
                "value_range": list(self._colour_range) if self._colour_range is not None else None}

    @property
    def _colour_range(self) -> tuple[float, float] | None:
        return self._drawing.value_range if self._drawing is not None else self._value_range

    def restore_state(self, state: Mapping[str, Any]) -> None:
        """Take over :meth:`state` of the recorder whose recording this one continues."""
        with self._lock:
            self._check_open()
            self._latest_t = state.get("latest_t")
            vr = state.get("value_range")
            self._value_range = (float(vr[0]), float(vr[1])) if vr is not None else None
            if self._drawing is not None:
                self._drawing.value_range = self._value_range
            if state.get("start_time_ns") is not None:
                self.start_time_ns = int(state["start_time_ns"])
                for rec in self._streams:
                    rec.send_recording_start_time_nanos(self.start_time_ns)

    def add_footer(self) -> bool:
        """Rewrite the closed file as one stream ending in Rerun's footer; False if skipped
        (:meth:`tigrain.io.rrd.RrdFile.add_footer`)."""
        if not self._closed:
            raise RecordingError("add_footer: close the recording first")
        return self._rrd.add_footer(self.recording_id, self.start_time_ns)

    @property
    def closed(self) -> bool:
        """True once :meth:`close` ran."""
        return self._closed

    def close(self, reason: str = "completed", ok: bool = True, footer: bool | None = None) -> None:
        """Write why the run stopped (static ``/run/status`` and properties), flush and close the file.

        ``footer`` (default: ``ok``) then calls :meth:`add_footer`.

        Idempotent: only the first call writes a reason.
        """
        with self._lock:
            if self._closed:
                return
            reason = str(reason)
            ok = bool(ok)
            for entity, values in self._status_messages(reason, ok):
                if entity is None:
                    self._send_property(*values)
                else:
                    self._log_static(entity, *values)
            self.flush()  # raises RecordingError (closed, file kept readable) when it cannot write
            self._closed = True
            atexit.unregister(self._close_at_exit)
            self._file.disconnect()
            self._rrd.close()
            if ok if footer is None else footer:
                self.add_footer()
            if self._viewer is not None:
                try:
                    self._viewer.flush(timeout_sec=1.0)
                except Exception:
                    pass
                self._viewer.disconnect()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> bool:
        if exc_type is None:
            self.close("completed", ok=True)
        elif isinstance(exc, StopSignal):
            self.close(exc.reason, ok=False)
        elif issubclass(exc_type, KeyboardInterrupt):
            self.close("interrupted (KeyboardInterrupt)", ok=False)
        else:
            message = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            self.close(f"error: {exc_type.__name__}: {message}" if message else f"error: {exc_type.__name__}", ok=False)
        return False

    def __repr__(self) -> str:
        state = "closed" if self._closed else "open"
        return f"Recorder('{self.path}', recording_id='{self.recording_id}', {state})"
