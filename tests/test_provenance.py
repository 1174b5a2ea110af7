"""What made a run (tigrain.provenance): the code's commit, the libraries, the machine; in
every recording, in the sweep table and in the analysis table."""

import subprocess
from pathlib import Path

import numpy as np
import pytest

import tigrain
from analysis.io import load_run, load_runs
from tigrain.errors import RecordingError
from tigrain.provenance import KERNEL_ENV, describe, provenance, source_commit
from tigrain.recorder import Recorder

ROOT = Path(__file__).resolve().parent.parent


def test_the_commit_is_this_checkouts_and_says_whether_tracked_files_differ():
    commit, modified = source_commit(ROOT)
    if not (ROOT / ".git").exists():  # an exported tree: nothing to report
        assert (commit, modified) == ("", False)
        return
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True)
    if head.returncode != 0:  # git refuses this checkout (e.g. another user's): no commit
        assert (commit, modified) == ("", False)
        return
    status = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain",
                             "--untracked-files=no"], capture_output=True, text=True,
                            check=True).stdout.strip()
    assert commit == head.stdout.strip() and len(commit) == 40
    assert modified == bool(status)


def test_no_commit_outside_a_checkouts_root(tmp_path):
    """A folder without .git, or a .git beside no tigrain package (a virtual environment
    inside another repository), reports no commit."""
    assert source_commit(tmp_path) == ("", False)
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    assert source_commit(tmp_path) == ("", False)  # a repository, but not tigrain's root


def test_provenance_names_versions_machine_and_kernel_settings(monkeypatch):
    for name in KERNEL_ENV:
        monkeypatch.delenv(name, raising=False)
    prov = provenance("x64")
    assert prov["tigrain_version"] == tigrain.__version__ and prov["arch"] == "x64"
    assert prov["numpy"] == np.__version__ and prov["taichi"].startswith("1.7")
    assert prov["rerun_sdk"].startswith("0.41") and prov["cpu_count"] >= 1
    assert not any(k.startswith("env.") for k in prov)
    monkeypatch.setenv("TIGRAIN_TI_FAST_MATH", "0")
    assert provenance()["env.TIGRAIN_TI_FAST_MATH"] == "0"
    line = describe(prov)
    assert line.startswith(f"tigrain {tigrain.__version__}, ") and "on x64" in line
    assert ("git " + prov["git_commit"][:7]) in line if prov["git_commit"] else (
        "not a git checkout" in line)


def test_recorded_read_back_and_updated(tmp_path):
    """The property round-trips with its types; set_provenance rewrites it (the last
    write is read); it is reserved for the recorder; a recording without it reads {}."""
    path = tmp_path / "p.rrd"
    prov = {"git_commit": "ab" * 20, "git_modified": True, "cpu_count": 2, "arch": ""}
    with Recorder(path, scene={"a": 1}, scene_toml="", version="0",
                  schema_version=tigrain.SCHEMA_VERSION, provenance=prov) as rec:
        rec.set_provenance({**prov, "arch": "x64"})
        with pytest.raises(RecordingError, match="reserved"):
            rec.set_property("provenance", "x")
    run = load_run(path)
    assert run.provenance == {"git_commit": "ab" * 20, "git_modified": True,
                              "cpu_count": 2, "arch": "x64"}
    assert "provenance" not in run.summary
    table = load_runs([path])
    assert table["provenance.git_commit"].to_pylist() == ["ab" * 20]
    assert table["provenance.git_modified"].to_pylist() == [True]
    bare = tmp_path / "bare.rrd"
    with Recorder(bare, scene={"a": 1}, scene_toml="", version="0",
                  schema_version=tigrain.SCHEMA_VERSION):
        pass
    assert load_run(bare).provenance == {}
    assert "provenance.git_commit" not in load_runs([bare]).column_names
