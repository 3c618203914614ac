"""`csom eval --cluster`: a local dask cluster of worker processes (loopback only) gives the
same results as one process, timings aside, and loses nothing when a worker is killed."""

from __future__ import annotations

import json
import os
import signal
import socket
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from csom_mapper import cli
from csom_mapper.evaluation.cluster import Cluster, ClusterSpec, parse_cluster
from csom_mapper.evaluation.errors import EvalError
from csom_mapper.evaluation.runner import evaluate
from csom_mapper.evaluation.spec import TIMING, EvalOptions, SeedResult

pytest.importorskip('distributed', reason='the cluster extra (dask distributed) is missing')
import dask

pytestmark = pytest.mark.slow

# Paper runs of 12 s (the worker is killed as the last seed starts, test below); figures need
# the SOM and both CSOM modes.
OPTIONS = EvalOptions(duration=12.0, methods=('csom-projected', 'csom-robot', 'som'))
SEEDS = [0, 1, 2]


def comparable(results: list[SeedResult]) -> str:
    """Every field of the results but the timings (the run's wall time, the methods') and
    the figure's name (there when one was drawn), as JSON, where a NaN equals itself."""
    return json.dumps([(r.seed, {m: {k: v for k, v in scores.items() if k not in TIMING}
                                 for m, scores in r.methods.items()},
                        {k: v for k, v in r.info.items() if k not in ('wall_s', 'figure')})
                       for r in results], sort_keys=True)


@pytest.fixture(scope='module')
def cluster() -> Iterator[Cluster]:
    """One two-worker cluster for the module (starting one costs seconds). Its scheduler
    steals no work: the killed worker's last seed must stay where the test saw it, and a
    steal between that look and the kill moved it to the other worker, so nothing died with
    the worker but a finished result (a CI run: 'redone' 0)."""
    with dask.config.set({'distributed.scheduler.work-stealing': False}), \
            Cluster(ClusterSpec(2, None)) as running:
        yield running


@pytest.fixture(scope='module')
def alone(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[SeedResult], Path]:
    """The seeds in this process (--jobs 1), with their figures."""
    figures = tmp_path_factory.mktemp('alone')
    return evaluate(OPTIONS, SEEDS, out_dir=figures, workers=1), figures


def test_a_local_cluster_gives_the_results_of_one_process(
        cluster: Cluster, alone: tuple[list[SeedResult], Path], tmp_path: Path) -> None:
    """Three seeds on two workers: the results of --jobs 1, in seed order, with each run's
    figure written here from the bytes the worker drew: the figure one process draws."""
    reference, figures = alone
    seen: list[int] = []
    assert len(cluster.client.scheduler_info()['workers']) == 2
    assert cluster.client.scheduler.address.startswith('tcp://127.0.0.1:')
    spread = evaluate(OPTIONS, SEEDS, out_dir=tmp_path, cluster=cluster,
                      progress=lambda done, total, r: seen.append(done))
    assert comparable(spread) == comparable(reference)
    assert seen == [1, 2, 3]
    names = sorted(p.name for p in tmp_path.glob('seed_*.png'))
    assert names == ['seed_0.png', 'seed_1.png', 'seed_2.png']
    for name in names:
        assert (tmp_path / name).read_bytes() == (figures / name).read_bytes()


def test_a_worker_killed_mid_run_loses_nothing(
        cluster: Cluster, alone: tuple[list[SeedResult], Path]) -> None:
    """The worker that holds the last seed killed (SIGKILL) once the first seed is done, so
    while that seed runs or waits on it: the scheduler runs it again on the other worker (or
    the restarted one), and every result is the one of one process. (The module's last use
    of its cluster.)"""
    client = cluster.client
    pids = client.run(os.getpid)
    killed: list[int] = []

    def kill_the_last_seeds_worker(done: int, total: int, result: SeedResult) -> None:
        """After the first result, kill the worker holding the last seed."""
        if killed:
            return
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline:
            for worker, keys in client.processing().items():
                if any(str(key).startswith(f'csom-eval-{SEEDS[-1]}-') for key in keys):
                    killed.append(pids[worker])
                    os.kill(pids[worker], signal.SIGKILL)
                    return
            time.sleep(0.02)

    spread = evaluate(OPTIONS, SEEDS, cluster=cluster, progress=kill_the_last_seeds_worker)
    redone = client.run_on_scheduler(
        lambda dask_scheduler: sum(ts.suspicious for ts in dask_scheduler.tasks.values()))
    assert killed, 'the last seed was never seen on a worker after the first result'
    assert redone >= 1  # its task was lost with its worker and run again
    assert comparable(spread) == comparable(alone[0])


@pytest.mark.parametrize(('text', 'match'), [
    ('local:0', 'local:N wants N workers'),
    ('local:x', 'local:N wants N workers'),
    ('tcp://nohost', 'write tcp://HOST:PORT'),
    ('tcp://h:99999', 'write tcp://HOST:PORT'),
    ('ray://h:1', 'use local:N'),
])
def test_a_bad_cluster_is_refused_naming_the_forms(text: str, match: str) -> None:
    """No worker count, a count that is no number, a tcp:// without a port or with one out
    of range, another scheme: EvalError naming the forms."""
    with pytest.raises(EvalError, match=match):
        parse_cluster(text)


def test_a_scheduler_that_does_not_answer_is_said_and_a_bad_form_exits_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A tcp:// address where no scheduler listens (a closed loopback port): EvalError saying
    so once the connect timeout passes; a bad form on the command line: one line, exit 2,
    before any run."""
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        port = s.getsockname()[1]
    with pytest.raises(EvalError, match=f'tcp://127.0.0.1:{port}: cannot reach the cluster'):
        Cluster(ClusterSpec(None, f'tcp://127.0.0.1:{port}'), connect_timeout=1.0).__enter__()
    assert cli.main(['eval', '--seeds', '0', '--duration', '5', '--cluster', 'local:',
                     '--out', str(tmp_path / 'a')]) == 2
    err = capsys.readouterr().err
    assert 'local:N wants N workers' in err and 'Traceback' not in err
    assert not (tmp_path / 'a').exists()
