"""``tigrain sweep --scheduler``: a Dask cluster started by hand, as users start one.

Each test starts ``dask scheduler`` and ``dask worker ADDRESS --nthreads 1`` processes of
its own on the loopback interface (each in a process group of its own, so that a worker
and its nanny die together), then runs ``tigrain sweep`` against it:

* the quick sweep on two workers, one of them SIGKILLed during a run after its first
  checkpoint: all four runs end once in ``sweep.csv``, the lost run resumed from its
  checkpoint, every recording whole, and every recording the same bits as the same sweep
  run ``--serial``;
* every worker lost: the sweep says so and exits 3; the same command, with a worker
  again, resumes it;
* a scheduler lost during the sweep (exit 3), one that cannot be reached, and workers that
  cannot import this tigrain or run another version: errors that name the address and the
  workers, before anything runs;
* the attempts a log opens and never ends, and a run whose killed worker had finished its
  recording, read rather than run again.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

import tigrain

from test_determinism import _equal, recorded_data

ROOT = Path(__file__).resolve().parent.parent
QUICK_SCENE = ROOT / "assets" / "scenes" / "quick.toml"
QUICK_SWEEP = ROOT / "assets" / "sweeps" / "quick.toml"
DASK = Path(sys.executable).with_name("dask")
ENV = dict(os.environ, OPENBLAS_NUM_THREADS="1", TIGRAIN_THREADS="1", MPLBACKEND="Agg",
           PYTHONUNBUFFERED="1")
CYCLES = "6"  # three checkpoints at record.checkpoint_cycles = 2

pytestmark = pytest.mark.skipif(not DASK.exists(), reason="the dask command is not installed")


class HandCluster:
    """A scheduler and workers started as a user starts them, in ``folder``."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.procs: list[subprocess.Popen] = []
        self.workers: list[subprocess.Popen] = []
        sched_file = folder / "scheduler.json"
        self._start([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0",
                     "--no-dashboard", "--scheduler-file", str(sched_file)], "scheduler")
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert sched_file.exists(), (folder / "scheduler.out").read_text()[-2000:]
        time.sleep(0.2)  # written whole
        self.address = json.loads(sched_file.read_text())["address"]

    def _start(self, cmd: list[str], name: str) -> subprocess.Popen:
        out = open(self.folder / f"{name}.out", "ab")
        proc = subprocess.Popen(cmd, cwd=self.folder, env=ENV, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True)
        self.procs.append(proc)
        return proc

    def add_worker(self, preload: str | None = None) -> subprocess.Popen:
        cmd = [str(DASK), "worker", self.address, "--nthreads", "1", "--no-dashboard",
               "--host", "127.0.0.1"]
        if preload is not None:
            script = self.folder / f"preload{len(self.workers)}.py"
            script.write_text(preload, encoding="utf-8")
            cmd += ["--preload", str(script)]
        proc = self._start(cmd, f"worker{len(self.workers)}")
        self.workers.append(proc)
        return proc

    def wait_for_workers(self, n: int) -> None:
        from distributed import Client

        with Client(self.address, timeout="30s") as client:
            client.wait_for_workers(n, timeout=90)

    def kill(self, proc: subprocess.Popen) -> None:
        """SIGKILL a worker and its nanny (its process group)."""
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)

    def worker_of(self, pid: int) -> subprocess.Popen | None:
        """The worker process group holding ``pid``."""
        try:
            group = os.getpgid(pid)
        except ProcessLookupError:
            return None
        return next((w for w in self.workers if w.pid == group), None)

    def close(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=30)


@pytest.fixture
def hand_cluster(tmp_path):
    folder = tmp_path / "cluster"
    folder.mkdir()
    cluster = HandCluster(folder)
    yield cluster
    cluster.close()


def sweep(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "apps.cli", "sweep", *args], cwd=ROOT,
                            env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            **kw)


def rows_of(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def running_with_checkpoint(out: Path) -> tuple[str, int] | None:
    """A run that started, wrote a checkpoint and has not ended: (its id, its worker's pid)."""
    for log in sorted(out.glob("*.log")):
        text = log.read_text(encoding="utf-8", errors="replace")
        if not (out / f"{log.stem}.ckpt.npz").exists() or "completed after" in text:
            continue
        starts = [ln for ln in text.splitlines() if ln.startswith("started ")]
        if starts and "(pid " in starts[-1]:
            return log.stem, int(starts[-1].split("(pid ")[1].split(")")[0])
    return None


def same_bits(a: Path, b: Path) -> list[str]:
    """What the recordings at ``a`` and ``b`` hold differently, leaving aside the log lines
    that say where the run's set-up came from and that it was resumed."""
    from analysis.io import load_run

    where = ("loading resumed", "set-up shared")
    data = []
    for path in (a, b):
        d = recorded_data(load_run(path))
        d["log"] = [e for e in d["log"] if not e[2].startswith(where)]
        data.append(d)
    da, db = data
    assert da.keys() == db.keys()
    return [k for k in da if not _equal(da[k], db[k])]


def test_quick_sweep_on_a_hand_started_cluster_survives_a_killed_worker(hand_cluster,
                                                                         tmp_path):
    for _ in range(2):
        hand_cluster.add_worker()
    hand_cluster.wait_for_workers(2)
    out = tmp_path / "cluster-out"
    args = [str(QUICK_SWEEP), "--cycles", CYCLES, "--set", "record.checkpoint_cycles=2"]
    proc = sweep(*args, "--scheduler", hand_cluster.address, "-o", str(out))
    killed = None
    deadline = time.monotonic() + 300
    while killed is None and proc.poll() is None and time.monotonic() < deadline:
        found = running_with_checkpoint(out) if out.exists() else None
        worker = hand_cluster.worker_of(found[1]) if found else None
        if worker is not None:
            hand_cluster.kill(worker)
            killed = found[0]
        time.sleep(0.05)
    stdout, stderr = proc.communicate(timeout=600)
    assert killed is not None, "no run was caught between its first checkpoint and its end"
    assert proc.returncode == 0, stderr[-3000:]
    assert f"cluster at {hand_cluster.address}: 2 workers" in stderr
    assert "lost worker tcp://127.0.0.1:" in stderr

    rows = {r["run_id"]: r for r in rows_of(out / "sweep.csv")}
    assert sorted(rows) == ["f20_dF100", "f20_dF150", "f40_dF100", "f40_dF150"]  # once each
    assert all(r["status"] == "completed" and r["n_cycles"] == CYCLES for r in rows.values())
    assert rows[killed]["attempts"] == "2" and float(rows[killed]["lost_time_s"]) > 0
    assert rows[killed]["resumes"] == "1"  # it went on from its checkpoint
    others = [r for rid, r in rows.items() if rid != killed]
    assert all(r["attempts"] == "1" and float(r["lost_time_s"]) == 0 for r in others)
    log = (out / f"{killed}.log").read_text()
    assert "attempt 2: 1 earlier attempt lost with its worker" in log
    assert "resuming from its checkpoint (cycle " in log
    assert (f"workers lost: 1; runs they held, redone: 1 ({killed}); worker time lost: "
            in stdout)
    assert not list(out.glob("*.ckpt.npz"))
    # the disk it said it would take (tigrain.io.size; a short quick run writes more than it)
    from tigrain.io.size import expected_bytes
    from tigrain.scene import load_scene

    assert "  recordings: about 2 MB expected (docs/recording.md)" in stdout
    expected = expected_bytes(load_scene(QUICK_SCENE), int(CYCLES))
    assert all(1.0 < (out / f"{rid}.rrd").stat().st_size / expected < 2.5 for rid in rows)

    serial = tmp_path / "serial-out"
    done = sweep(*args, "--serial", "-o", str(serial), "--no-progress")
    _, err = done.communicate(timeout=600)
    assert done.returncode == 0, err[-3000:]
    serial_rows = {r["run_id"]: r for r in rows_of(serial / "sweep.csv")}
    for rid in rows:
        assert not same_bits(out / f"{rid}.rrd", serial / f"{rid}.rrd"), rid
        for col in ("B_m", "se_B_hac_m", "r2", "acc_harmonic_g", "acc_max_g",
                    "contact_loss_percent", "n_cycles", "stop_reason"):  # the same table
            assert rows[rid][col] == serial_rows[rid][col], (rid, col)


def test_every_worker_lost_stops_the_sweep_and_the_same_command_resumes(hand_cluster,
                                                                        tmp_path):
    shutil.copy(QUICK_SCENE, tmp_path / "quick.toml")
    path = tmp_path / "one.toml"
    path.write_text('scene = "quick.toml"\n[[runs]]\nid = "long"\n'
                    '"record.checkpoint_cycles" = 2\n', encoding="utf-8")
    worker = hand_cluster.add_worker()
    hand_cluster.wait_for_workers(1)
    out = tmp_path / "out"
    cmd = [str(path), "--scheduler", hand_cluster.address, "-o", str(out), "--cycles", CYCLES,
           "--worker-wait", "3"]
    proc = sweep(*cmd)
    deadline = time.monotonic() + 300
    while not (out / "long.ckpt.npz").exists() and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    hand_cluster.kill(worker)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 3, stderr[-3000:]
    assert "all workers of the cluster were lost and none joined within 3 s" in stderr
    assert "1 of 1 runs not ended; the same command resumes them" in stderr

    hand_cluster.add_worker()
    hand_cluster.wait_for_workers(1)
    again = sweep(*cmd)
    _, stderr = again.communicate(timeout=600)
    assert again.returncode == 0, stderr[-3000:]
    assert "resuming from its checkpoint" in (out / "long.log").read_text()
    (row,) = rows_of(out / "sweep.csv")
    assert row["status"] == "completed" and row["n_cycles"] == CYCLES and row["resumes"] == "1"


def test_an_unreachable_scheduler_is_one_line_naming_it(tmp_path):
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    proc = sweep(str(QUICK_SWEEP), "--scheduler", address, "-o", str(tmp_path / "out"),
                 "--connect-timeout", "2")
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 3
    first = stderr.strip().splitlines()[0]
    assert first.startswith(f"tigrain sweep: cannot reach the Dask scheduler at '{address}' "
                            "within 2 s"), stderr
    assert "Traceback" not in stderr


def test_workers_without_this_tigrain_are_named_before_anything_runs(hand_cluster,
                                                                      tmp_path):
    hand_cluster.add_worker(preload="import sys\nsys.modules['tigrain'] = None\n")
    hand_cluster.add_worker(preload="import tigrain\ntigrain.__version__ = '0.0.9'\n")
    hand_cluster.wait_for_workers(2)
    out = tmp_path / "out"
    proc = sweep(str(QUICK_SWEEP), "--scheduler", hand_cluster.address, "-o", str(out))
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 3, stderr[-3000:]
    assert "2 workers of the cluster run other code than this process" in stderr
    lines = stderr.splitlines()
    assert any("cannot run tigrain (" in ln and "tigrain" in ln for ln in lines), stderr
    assert any(f"tigrain 0.0.9 (here: tigrain {tigrain.__version__})" in ln for ln in lines), stderr
    assert "Traceback" not in stderr and "deserializ" not in stderr
    assert not list(out.glob("*.log"))  # nothing ran


def test_a_lost_scheduler_stops_the_sweep_with_exit_3(hand_cluster, tmp_path):
    hand_cluster.add_worker()
    hand_cluster.wait_for_workers(1)
    out = tmp_path / "out"
    proc = sweep(str(QUICK_SWEEP), "--scheduler", hand_cluster.address, "-o", str(out))
    deadline = time.monotonic() + 300
    while not (out.exists() and list(out.glob("*.log"))) and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.05)
    hand_cluster.kill(hand_cluster.procs[0])  # the scheduler
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 3, stderr[-3000:]
    assert "tigrain sweep: lost the Dask scheduler (" in stderr
    assert "4 of 4 runs not ended; the same command resumes them" in stderr
    assert "Traceback" not in stderr


def test_lost_attempts_are_the_attempts_a_log_opens_and_never_ends(tmp_path):
    """What a row's ``attempts`` and ``lost_time_s`` come from: the attempts of a run in a
    log that open (``started ... at TIME UTC``) and never end."""
    from tigrain.sweep.worker import lost_attempts

    log = tmp_path / "r.log"
    assert lost_attempts(log) == (0, 0.0)  # no log: nothing ran yet
    log.write_text("started r on h (pid 1) at 2026-12-24 10:00:00.0 UTC\n[loading] cycle 1\n"
                   "started r on h (pid 2) at 2026-12-24 10:00:07.5 UTC\n"
                   "resuming from its checkpoint (cycle 2)\ncompleted after 3.0 s\n")
    assert lost_attempts(log) == (1, 7.5)
    # a batch that stopped at another run's failure ended; a killed one did not
    log.write_text("started a, b as one batch of 2 on h (pid 1) at 2026-12-24 10:00:00.0 UTC\n"
                   "the batch stopped at a failure of b; running again without it\n"
                   "started a on h (pid 1) at 2026-12-24 10:00:04.0 UTC\n")
    t_end = 1798106410.0  # 2026-12-24 10:00:10 UTC: the killed attempt's last write
    os.utime(log, (t_end, t_end))
    assert lost_attempts(log) == (1, 6.0)


def test_a_run_its_killed_worker_had_finished_is_not_run_again(tmp_path):
    """A worker that dies after closing a recording (say, killed for memory in the rewrite
    at its end) leaves a finished recording and a log whose attempt never ended: the task
    given again reads the recording instead of running it again."""
    from analysis.readings import READER
    from tigrain.sweep import execute_batch, load_sweep, make_task, plan

    shutil.copy(QUICK_SCENE, tmp_path / "quick.toml")
    path = tmp_path / "one.toml"
    path.write_text('scene = "quick.toml"\n[[runs]]\nid = "done"\n', encoding="utf-8")
    out = tmp_path / "out"
    proc = sweep(str(path), "--serial", "-o", str(out), "--cycles", "1", "--no-progress")
    _, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr[-3000:]
    (spec,) = plan(load_sweep(path), out, cycles=1, reader=READER)
    assert spec.finished
    rrd, log = out / "done.rrd", out / "done.log"
    before = rrd.stat().st_mtime_ns, rrd.read_bytes()
    log.write_text("started done on h (pid 1) at 2026-12-24 10:00:00.0 UTC\n", encoding="utf-8")
    (outcome,) = execute_batch([make_task(spec)], READER, in_process=True, echo=False)
    assert outcome["status"] == "completed" and outcome["attempts"] == 2
    assert outcome["readings"]["n_cycles"] == 1
    assert (rrd.stat().st_mtime_ns, rrd.read_bytes()) == before  # not written again
    assert "an earlier attempt had finished the recording (attempt 2" in log.read_text()
