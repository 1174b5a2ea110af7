"""What made a run: the code's commit, the libraries' versions, the machine, the settings
that change the bits. Written into every recording (property ``provenance``,
docs/recording.md) so that a result can be traced to the code and build that gave it:
the package version alone is the same for every commit.

Taichi-free (the Taichi version is read from the installed package's metadata): the
analysis side may import it.
"""

from __future__ import annotations

import functools
import os
import platform
import subprocess
from importlib import metadata
from pathlib import Path

from .. import __version__

#: The environment variables of ``tigrain.runtime`` that change how the kernels are compiled
#: (and so may change the bits of a result) or how many threads run them; recorded when set.
KERNEL_ENV = ("TIGRAIN_TI_FAST_MATH", "TIGRAIN_TI_ADVANCED_OPT", "TIGRAIN_TI_OPTIONS",
              "TIGRAIN_THREADS")

_PACKAGES = {"numpy": "numpy", "scipy": "scipy", "taichi": "taichi", "rerun_sdk": "rerun-sdk"}


def _source_root() -> Path:
    """The folder that holds the ``tigrain`` package (a checkout's root for an editable or
    source install; site-packages for a wheel)."""
    from .. import __file__ as package_init

    return Path(package_init).resolve().parent.parent


def _git(root: Path, *args: str) -> str | None:
    try:
        out = subprocess.run(["git", "-C", str(root), *args], capture_output=True,
                             text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):  # no git, or it hung
        return None
    return out.stdout.strip() if out.returncode == 0 else None


@functools.lru_cache(maxsize=None)
def source_commit(root: Path | None = None) -> tuple[str, bool]:
    """``(commit, modified)`` of the git checkout the package runs from: the commit's full
    hash and whether tracked files differ from it (untracked files are not counted).
    ``("", False)`` when the package is not in a checkout's root (an installed wheel, an
    exported tree) or git is not there. Only a ``.git`` beside the package counts, so a
    virtual environment inside some other repository does not report that one's commit."""
    root = _source_root() if root is None else Path(root)
    if not (root / ".git").exists() or not (root / "tigrain").is_dir():
        return "", False
    commit = _git(root, "rev-parse", "HEAD")
    if not commit:
        return "", False
    status = _git(root, "status", "--porcelain", "--untracked-files=no")
    return commit, bool(status)


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return ""


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def provenance(arch: str = "") -> dict[str, str | bool | int]:
    """The provenance of a run made by this process, as flat typed values:
    ``tigrain_version``, ``git_commit`` (``""`` outside a git checkout), ``git_modified``,
    ``python``, ``numpy``, ``scipy``, ``taichi``, ``rerun_sdk`` (versions), ``platform``,
    ``machine``, ``cpu``, ``cpu_count``, ``arch`` (the Taichi backend in use, if given) and
    ``env.NAME`` for each of :data:`KERNEL_ENV` that is set."""
    commit, modified = source_commit()
    out: dict[str, str | bool | int] = {
        "tigrain_version": __version__,
        "git_commit": commit,
        "git_modified": modified,
        "python": platform.python_version(),
    }
    out.update({key: _version(dist) for key, dist in _PACKAGES.items()})
    out.update({"platform": platform.platform(), "machine": platform.machine(),
                "cpu": _cpu_model(), "cpu_count": os.cpu_count() or 0, "arch": arch})
    out.update({f"env.{name}": os.environ[name] for name in KERNEL_ENV
                if name in os.environ})
    return out


#: The keys kept for each process that wrote part of a resumed run (``processes.KEY``).
PROCESS_KEYS = ("git_commit", "git_modified", "tigrain_version", "taichi", "arch", "cpu")


def process_entry(prov: dict, from_cycle: int) -> dict[str, str | bool | int]:
    """A process's part of a run's history, for a checkpoint (JSON-able): the
    :data:`PROCESS_KEYS` of ``prov`` and ``from_cycle``, the load cycle it started from (0
    for the process that set the bed up)."""
    return {**{k: prov.get(k, False if k == "git_modified" else "") for k in PROCESS_KEYS},
            "from_cycle": int(from_cycle)}


def with_history(prov: dict, earlier: list[dict], from_cycle: int) -> dict:
    """``prov`` (this process's) with the history of the run it continues: ``resumes``, how
    many times the run was resumed (0: one process made it all); and, for a resumed run,
    ``processes.KEY`` for each of :data:`PROCESS_KEYS` and ``processes.from_cycle``, lists
    with one element a process in order, ``earlier`` (from the checkpoint) and this one
    last. A resumed run may so be told apart from one made by one process, and a run
    continued by other code from one continued by the same."""
    out = dict(prov)
    out["resumes"] = len(earlier)
    if earlier:
        entries = [*earlier, process_entry(prov, from_cycle)]
        for key in (*PROCESS_KEYS, "from_cycle"):
            out[f"processes.{key}"] = [e[key] for e in entries]
    return out


def describe(prov: dict) -> str:
    """One line for a run's summary: ``tigrain 0.1.0, git 8191152 (modified), Taichi 1.7.4
    on x64``."""
    commit = str(prov.get("git_commit", ""))
    code = f"git {commit[:7]}" + (" (modified)" if prov.get("git_modified") else "") \
        if commit else "not a git checkout"
    arch = f" on {prov['arch']}" if prov.get("arch") else ""
    line = (f"tigrain {prov.get('tigrain_version', '?')}, {code}, Taichi "
            f"{prov.get('taichi', '?')}{arch}, Python {prov.get('python', '?')}")
    resumes = int(prov.get("resumes", 0) or 0)
    if resumes:
        line += f"; resumed {resumes} time{'s' if resumes > 1 else ''}"
        commits = prov.get("processes.git_commit") or []
        modified = prov.get("processes.git_modified") or []
        mine = (commit, bool(prov.get("git_modified")))
        others = sorted({(f"git {c[:7]}" + (" (modified)" if m else "")) if c
                         else "an unknown commit"
                         for c, m in zip(commits, modified) if (c, bool(m)) != mine})
        if others:
            line += ", parts by " + ", ".join(others)
    return line
