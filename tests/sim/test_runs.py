"""The run layer of ``pivot sim`` and ``pivot study``: the same rows in this process, on a local Dask
cluster and on a cluster started by hand (a scheduler and two workers on 127.0.0.1); a worker
killed mid-study; a study resumed after SIGKILL of the CLI; a run that raises."""

from __future__ import annotations

import csv
import gzip
import json
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from pivot_nav.cli.main import build_app

REPO = Path(__file__).resolve().parents[2]
# A short study with real events: in the woods geometry stops within metres (an FP takeover) and
# PIVOT asks the simulated VLM; 40 s of simulated time per run, about a second of CPU.
ARGS = ["sim", "--segment", "woods", "--seeds", "0-1", "--no-bags", "--set", "sim.trial.max_time_s=40"]
CLI = [sys.executable, "-c", "from pivot_nav.cli.main import main; main()"]


def _env() -> dict[str, str]:
    # As docs/usage.md starts workers: Dask's task profiler off.
    return {
        **os.environ,
        "PYTHONPATH": str(REPO / "src"),
        "DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED": "False",
    }


def _outputs(run: Path) -> tuple[list[dict[str, str]], str]:
    with (run / "runs.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    return rows, (run / "table.md").read_text()


def _pivot(*args: str) -> Any:
    result = CliRunner().invoke(build_app(), list(args))
    assert result.exit_code == 0, result.output
    return result


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[dict[str, str]], str]:
    """The study run here, one run after the other (``--workers 1``)."""
    run = tmp_path_factory.mktemp("here")
    _pivot(*ARGS, "--workers", "1", "--out", str(run))
    rows, table = _outputs(run)
    assert len(rows) == 2 * 2 * 2  # two worlds, two methods, the woods and the complete route
    assert {r["method"] for r in rows} == {"geometry", "pivot"} and all(r["error"] == "" for r in rows)
    woods = [r for r in rows if r["segment"] == "woods"]
    assert all(r["fp"] == "1" for r in woods if r["method"] == "geometry")
    assert sum(int(r["vlm_queries"]) for r in woods if r["method"] == "pivot") > 0
    return rows, table


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _Cluster:
    """A ``dask scheduler`` and ``dask worker`` processes on 127.0.0.1, as a user starts them."""

    def __init__(self) -> None:
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.procs: list[subprocess.Popen[bytes]] = []
        self._start(["scheduler", "--host", "127.0.0.1", "--port", str(self.port), "--no-dashboard"])

    def _start(self, args: list[str]) -> subprocess.Popen[bytes]:
        proc = subprocess.Popen(
            [sys.executable, "-m", "dask", *args], cwd=REPO, env=_env(),
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        self.procs.append(proc)
        return proc

    def add_workers(self, n: int) -> None:
        from dask.distributed import Client

        for _ in range(n):
            self._start(["worker", self.address, "--nthreads", "1", "--no-nanny", "--no-dashboard"])
        with Client(self.address, timeout="30s") as client:
            alive = sum(p.poll() is None for p in self.procs[1:])
            client.wait_for_workers(alive, timeout=60)

    def close(self) -> None:
        for p in reversed(self.procs):  # the workers first: nothing left to hand their runs to
            if p.poll() is None:
                p.kill()
            p.wait()


@pytest.fixture(scope="module")
def cluster() -> Iterator[_Cluster]:
    c = _Cluster()
    try:
        c.add_workers(2)
        yield c
    finally:
        c.close()


@pytest.mark.slow
def test_the_same_rows_here_on_a_local_cluster_and_on_a_cluster_started_by_hand(
    reference: tuple[list[dict[str, str]], str], cluster: _Cluster, tmp_path: Path
) -> None:
    for name, how in (("local", ["--workers", "2"]), ("by-hand", ["--scheduler", cluster.address])):
        _pivot(*ARGS, *how, "--out", str(tmp_path / name))
        rows, table = _outputs(tmp_path / name)
        assert rows == reference[0], name
        assert table == reference[1], name
        assert len(list((tmp_path / name / "runs").glob("*.json.gz"))) == 4


def test_a_run_that_raises_is_a_row_with_its_error_and_the_others_finish(
    cluster: _Cluster, tmp_path: Path
) -> None:
    from pivot_nav.config import PivotConfig, apply_overrides
    from pivot_nav.config.profiles import profile_overrides
    from pivot_nav.sim.report import write_runs_csv
    from pivot_nav.sim.runs import RunStore, TrialJob, run_jobs
    from pivot_nav.sim.study import StudyResult, StudySpec

    cfg = apply_overrides(PivotConfig(), profile_overrides("fast"))
    jobs = [
        TrialJob(world_seed=0, segment="door", method="geometry"),
        TrialJob(world_seed=0, segment="door", method="pivot", assessor="replay"),  # no recording
        TrialJob(world_seed=1, segment="door", method="geometry"),
    ]
    store = RunStore(tmp_path / "runs", cfg)
    records = run_jobs(jobs, cfg, scheduler=cluster.address, store=store)
    assert [r.ok for r in records] == [True, False, True]
    assert records[1].error == (
        "ConfigError: the replay assessor needs semantic.replay_path (a JSONL recording)"
    )
    assert [store.path(j).is_file() for j in jobs] == [True, False, True]  # a failed run runs again
    spec = StudySpec(seeds=(0, 1), segment="door")
    study = StudyResult(spec, spec.points(), records, owners=[[0]] * 3, vlm="replay")
    with write_runs_csv(tmp_path / "runs.csv", study).open() as fh:
        rows = list(csv.DictReader(fh))
    failed = [r for r in rows if r["error"]]
    assert len(rows) == 2 * 2 + 1 and len(failed) == 1
    assert failed[0]["method"] == "pivot" and failed[0]["seed"] == "0" and failed[0]["segment"] == ""
    assert failed[0]["error"].startswith("ConfigError: the replay assessor")
    # A door is a stopper: geometry's takeovers there are true positives.
    assert all(r["tp"] == r["interventions"] == "1" for r in rows if not r["error"])


def test_a_worker_killed_mid_study_loses_nothing(
    reference: tuple[list[dict[str, str]], str], cluster: _Cluster, tmp_path: Path
) -> None:
    from dask.distributed import Client

    run = tmp_path / "killed"
    cli = subprocess.Popen(
        [*CLI, *ARGS, "--scheduler", cluster.address, "--out", str(run)], cwd=REPO, env=_env(),
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )  # fmt: skip
    victim = None
    with Client(cluster.address, timeout="30s") as client:
        deadline = time.monotonic() + 60
        while victim is None and time.monotonic() < deadline and cli.poll() is None:
            pids = client.run(os.getpid)
            for addr, tasks in client.processing().items():
                if tasks and addr in pids and len(pids) == 2:
                    victim = (addr, int(pids[addr]), list(tasks))
                    break
            time.sleep(0.05)
        assert victim is not None, "no run in flight on a worker"
        os.kill(victim[1], signal.SIGKILL)  # the machine dies with a run on it
        out = cli.communicate(timeout=120)[0].decode()
        assert cli.returncode == 0, out
        assert victim[0] not in client.scheduler_info()["workers"]
    rows, table = _outputs(run)
    assert rows == reference[0] and table == reference[1]
    assert "4 ran, 0 resumed from runs/, 0 reused, 0 failed" in out
    cluster.add_workers(1)  # back to two for whatever runs next


def test_resume_after_sigkill_runs_only_the_missing_runs(
    reference: tuple[list[dict[str, str]], str], tmp_path: Path
) -> None:
    run = tmp_path / "resumed"
    cli = subprocess.Popen(
        [*CLI, *ARGS, "--workers", "1", "--out", str(run)], cwd=REPO, env=_env(),
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    finished: list[Path] = []
    deadline = time.monotonic() + 120
    while not finished and time.monotonic() < deadline and cli.poll() is None:
        finished = sorted((run / "runs").glob("*.json.gz")) if (run / "runs").is_dir() else []
        time.sleep(0.05)
    cli.send_signal(signal.SIGKILL)
    cli.wait(timeout=30)
    assert cli.returncode == -signal.SIGKILL, "the study ended before it could be interrupted"
    finished = sorted((run / "runs").glob("*.json.gz"))
    assert 1 <= len(finished) < 4 and not (run / "runs.csv").exists()
    for f in finished:  # every file there is whole: written atomically
        with gzip.open(f, "rt") as fh:
            assert json.load(fh)["result"]["metrics"]["segments"]
    stamps = {f: f.stat().st_mtime_ns for f in finished}
    doc = json.loads(_pivot("sim", "--resume", str(run), "--json").stdout)
    assert doc["runs"] == {"ran": 4 - len(finished), "resumed": len(finished), "reused": 0}
    assert {f: f.stat().st_mtime_ns for f in finished} == stamps  # read, not run again
    rows, table = _outputs(run)
    assert rows == reference[0] and table == reference[1]
