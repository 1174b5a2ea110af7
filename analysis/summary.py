"""One run's readings: settlement law, acceleration, contact loss and causality.

:func:`summarize_run` reduces a recording (anything with the reader's ``Run`` interface:
``scene``, ``cycle_series(name)``, ``stop_reason``, ``path``) to a flat dict of numbers,
the row that :mod:`analysis.table` lays out as the paper's Table 1. It reads only the
per-cycle entities of the recording contract:

* ``/cycles/settlement`` ``h(n)`` (m): the log law ``h = A + B ln n`` (paper, section 2.3);
* ``/cycles/acceleration_amplitude`` (g): the median over the cycles of the sleeper's
  acceleration amplitude at the load frequency, ``acc_harmonic_g``: what an accelerometer on
  the sleeper reports at the drive frequency, and the acceleration the figures and the
  B-against-acceleration fits use (docs/calibration.md, "The acceleration measure");
* ``/cycles/peak_acceleration`` (g): its maximum and median over the cycles;
* ``/cycles/permanent_contacts`` ``z(n)``: the permanent contact loss
  ``100 (z(1) - z(last)) / z(1)`` % and, with ``h``, both Granger readings
  (paper, ``autoreg_1`` .. ``autoreg_3``).

:func:`cycle_series` reads one per-cycle series of a run (empty where the run has none) and
:func:`paired_cycles` the settlement and permanent contacts on the cycles both hold (the
series of the Granger tests and of the figure ``causality``).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from . import _validate as v
from .causality import granger
from .settlement import fit_log_law
from tigrain.io.schema import CYCLE_PATHS

__all__ = ["RunLike", "SCENE_KEYS", "cycle_series", "paired_cycles", "summarize_run", "default_lags"]

#: Summary key -> resolved scene parameter copied into the summary (None when absent).
SCENE_KEYS: dict[str, str] = {
    "frequency_hz": "load.frequency",
    "dF_N": "load.dF",
    "F0_N": "load.F0",
    "grains_count": "grains.count",
    "width_fraction": "sleeper.width_fraction",
    "cycles_planned": "load.cycles",
    "seed": "seed",
}

READINGS = ("joint", "directional")


class RunLike(Protocol):
    """What :func:`summarize_run` needs of a run (``analysis.io.Run`` has it)."""

    scene: dict[str, Any]
    stop_reason: str | None
    path: Any

    def cycle_series(self, name: str) -> tuple[np.ndarray, np.ndarray]: ...


def cycle_series(run, path: str) -> tuple[np.ndarray, np.ndarray]:
    """``run.cycle_series(path)``, or two empty arrays when the run has no such entity (a
    run stopped before its first cycle)."""
    try:
        n, x = run.cycle_series(path)
    except KeyError:
        return np.zeros(0, dtype=np.int64), np.zeros(0)
    return np.asarray(n), np.asarray(x, dtype=np.float64)


def paired_cycles(run) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(n, h, z)``: settlement (m) and permanent contacts on the cycles both hold."""
    n_h, h = cycle_series(run, CYCLE_PATHS["settlement"])
    n_z, z = cycle_series(run, CYCLE_PATHS["permanent_contacts"])
    common, ih, iz = np.intersect1d(n_h, n_z, return_indices=True)
    return common, h[ih], z[iz]


def default_lags(n_cycles: int) -> int:
    """The paper's autoregression order ``l = N / 100``, at least 1: ``max(1, N // 100)``."""
    return max(1, n_cycles // 100)


def _float(x) -> float | None:
    return None if x is None else float(x)


def _consecutive(n: np.ndarray) -> bool:
    return n.size > 0 and bool(np.all(np.diff(n) == 1))


def summarize_run(
    run: RunLike, lags: int | None = None, n_min: float = 1, alpha: float = 0.01
) -> dict[str, Any]:
    """Readings of one run as a flat dict (JSON- and CSV-friendly values).

    Parameters
    ----------
    run : RunLike
        A run (``analysis.io.load_run(path)``, or any object with the same attributes).
    lags : int or None, default None
        Granger autoregression order ``l``; ``None`` uses ``max(1, N // 100)`` with ``N`` the
        number of cycles holding both ``h`` and ``z``.
    n_min : float, default 1
        First cycle of the log-law fit window (the Granger tests use every cycle).
    alpha : float, default 0.01
        Granger risk level.

    Returns
    -------
    dict
        Keys name their unit as a suffix: SI values (``_m``, ``_N``, ``_hz``), ``_g`` in
        units of g, ``_percent``; keys without one are counts, cycle numbers, flags, texts
        or dimensionless.
        ``path``, ``stop_reason``; the scene values of :data:`SCENE_KEYS` (``frequency_hz``,
        ``dF_N``, ``F0_N``, ``grains_count``, ``width_fraction``, ``cycles_planned``, ``seed``);
        ``n_cycles`` (cycles of ``h``);
        log law: ``A_m`` (m), ``B_m`` (m per e-fold of cycles), ``se_B_m`` (classical) and
        ``se_B_hac_m`` (Newey-West) standard errors of ``B`` (m), ``r2``, ``n_min`` (first
        cycle of the fit window), ``n_used``, ``law_error`` (why the fit failed, else None);
        ``acc_harmonic_g``: median over the cycles of the sleeper's acceleration amplitude
        at the load frequency, g (the acceleration of the figures and fits);
        ``acc_max_g``, ``acc_median_g``: maximum and median over the cycles of the peak
        ``|a|`` of a cycle, g (set by the hardest contact of the sleeper: landings);
        ``contact_loss_percent``: ``100 (z(1) - z(last)) / z(1)`` (None if ``z(1) = 0``);
        Granger: ``lags``, ``alpha``, ``granger_nobs``, and for ``reading`` in
        (``joint``, ``directional``): ``{reading}_F``, ``{reading}_df``,
        ``{reading}_critical``, ``{reading}_p_value``, ``{reading}_reject``;
        ``granger_error`` (why the tests could not run, e.g. too few cycles, else None).
        Values that could not be computed are None.

    Notes
    -----
    ``h`` and ``z`` are paired on their common cycle numbers, which must be consecutive for
    the Granger tests; the trends use the true cycle numbers (see
    :func:`analysis.causality.granger`'s ``first_cycle``). The fits that cannot run (a
    short or broken run) leave None and a reason instead of raising, so a sweep's table
    still has a row for every run.
    """
    if lags is not None:
        lags = v.positive_int("lags", lags)
    alpha = v.probability("alpha", alpha)
    scene = dict(getattr(run, "scene", {}) or {})
    out: dict[str, Any] = {
        "path": str(getattr(run, "path", "")),
        "stop_reason": getattr(run, "stop_reason", None),
    }
    out.update({key: scene.get(name) for key, name in SCENE_KEYS.items()})

    n_h, h = cycle_series(run, CYCLE_PATHS["settlement"])
    n_z, z = cycle_series(run, CYCLE_PATHS["permanent_contacts"])
    _, acc = cycle_series(run, CYCLE_PATHS["peak_acceleration"])
    _, harmonic = cycle_series(run, CYCLE_PATHS["acceleration_amplitude"])
    out["n_cycles"] = int(n_h.size)

    # Settlement law.
    law = dict(A_m=None, B_m=None, se_B_m=None, se_B_hac_m=None, r2=None, n_used=None,
               law_error=None)
    try:
        fit = fit_log_law(n_h, h, n_min=n_min)
        law.update(A_m=fit.A, B_m=fit.B, se_B_m=fit.se_B, se_B_hac_m=fit.se_B_hac, r2=fit.r2,
                   n_used=fit.n_used)
    except ValueError as exc:
        law["law_error"] = str(exc)
    out["n_min"] = n_min
    out.update(law)

    # Acceleration and contact loss.
    acc = acc[np.isfinite(acc)]
    harmonic = harmonic[np.isfinite(harmonic)]
    out["acc_harmonic_g"] = _float(np.median(harmonic)) if harmonic.size else None
    out["acc_max_g"] = _float(np.max(acc)) if acc.size else None
    out["acc_median_g"] = _float(np.median(acc)) if acc.size else None
    order = np.argsort(n_z, kind="stable")
    z_sorted = z[order]
    if z_sorted.size and z_sorted[0] != 0:
        out["contact_loss_percent"] = float(100.0 * (z_sorted[0] - z_sorted[-1]) / z_sorted[0])
    else:
        out["contact_loss_percent"] = None

    # Causality on the cycles where both series exist.
    common, ih, iz = np.intersect1d(n_h, n_z, return_indices=True)
    n_pair = int(common.size)
    out["lags"] = default_lags(n_pair) if lags is None else lags
    out["alpha"] = alpha
    out["granger_nobs"] = None
    for reading in READINGS:
        for field in ("F", "df", "critical", "p_value", "reject"):
            out[f"{reading}_{field}"] = None
    out["granger_error"] = None
    if not _consecutive(common):
        out["granger_error"] = "cycles of h and z are missing or not consecutive"
        return out
    try:
        for reading in READINGS:
            res = granger(h[ih], z[iz], out["lags"], reading=reading, alpha=alpha,
                          first_cycle=int(common[0]))
            out[f"{reading}_F"] = res.F
            out[f"{reading}_df"] = res.df
            out[f"{reading}_critical"] = res.critical
            out[f"{reading}_p_value"] = res.p_value
            out[f"{reading}_reject"] = res.reject
            out["granger_nobs"] = res.nobs
    except ValueError as exc:
        out["granger_error"] = str(exc)
    return out
