"""What made a run (tigrain.io.provenance): the code's commit, the libraries, the machine; in
every recording, in the sweep table and in the analysis table."""

import subprocess
from pathlib import Path

import numpy as np
import pytest

import tigrain
from analysis.io import load_run, load_runs
from tigrain.errors import RecordingError
from tigrain.io.provenance import KERNEL_ENV, describe, provenance, source_commit
from tigrain.io.recorder import Recorder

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


def test_a_resumed_runs_history_names_every_process():
    """``with_history``: one process, ``resumes`` 0 and no lists; resumed, a list a key with
    one element a process in order (the checkpoint's, then this one's), and the summary
    line says so and names the other code."""
    from tigrain.io.provenance import PROCESS_KEYS, process_entry, with_history

    first = {"git_commit": "aa" * 20, "git_modified": False, "tigrain_version": "0.1.0",
             "taichi": "1.7.4", "arch": "x64", "cpu": "A", "python": "3.11"}
    alone = with_history(first, [], 0)
    assert alone["resumes"] == 0 and not any(k.startswith("processes.") for k in alone)
    assert "resumed" not in describe(alone)
    second = {**first, "git_commit": "bb" * 20, "git_modified": True, "cpu": "B"}
    done = with_history(second, [process_entry(first, 0)], 40)
    assert done["resumes"] == 1 and done["git_commit"] == "bb" * 20
    assert done["processes.git_commit"] == ["aa" * 20, "bb" * 20]
    assert done["processes.git_modified"] == [False, True]
    assert done["processes.cpu"] == ["A", "B"]
    assert done["processes.from_cycle"] == [0, 40]
    assert set(k[len("processes."):] for k in done if k.startswith("processes.")) == {
        *PROCESS_KEYS, "from_cycle"}
    line = describe(done)
    assert "git bbbbbbb (modified)" in line
    assert line.endswith("; resumed 1 time, parts by git aaaaaaa")
    same = with_history(first, [process_entry(first, 0), process_entry(first, 10)], 20)
    assert same["resumes"] == 2 and describe(same).endswith("; resumed 2 times")
    old = with_history(first, [process_entry({}, 0)], 10)  # an unknown process
    assert old["processes.git_commit"] == ["", "aa" * 20]
    assert describe(old).endswith("parts by an unknown commit")


def test_the_history_round_trips_through_a_recording(tmp_path):
    """The lists keep their element types in the property and in ``load_runs``."""
    from tigrain.io.provenance import process_entry, with_history

    first = {"git_commit": "aa" * 20, "git_modified": False, "arch": "x64"}
    prov = with_history({**first, "git_modified": True}, [process_entry(first, 0)], 7)
    path = tmp_path / "r.rrd"
    with Recorder(path, scene={"a": 1}, scene_toml="", version="0",
                  schema_version=tigrain.SCHEMA_VERSION, provenance=prov):
        pass
    run = load_run(path)
    assert run.provenance["resumes"] == 1
    assert list(run.provenance["processes.git_modified"]) == [False, True]
    assert list(run.provenance["processes.from_cycle"]) == [0, 7]
    assert list(run.provenance["processes.git_commit"]) == ["aa" * 20, "aa" * 20]
    table = load_runs([path])
    assert table["provenance.resumes"].to_pylist() == [1]
