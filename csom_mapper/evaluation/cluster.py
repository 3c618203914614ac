"""`csom eval --cluster`: the runs of a sweep on a Dask distributed cluster.

    --cluster local:N            a cluster of N worker processes on this machine (loopback)
    --cluster tcp://HOST:PORT    a running scheduler (`dask scheduler`) and its workers

Why Dask distributed (not Ray): it is pure-Python wheels (dask, distributed, and small
dependencies), where Ray brings a native core and its own object store of some hundred
megabytes; a local cluster is up in about a second; a worker on another machine is one
command (`dask worker tcp://HOST:8786` in a venv with csom_mapper installed, docs/evaluation.md);
and when a worker dies the scheduler runs its tasks again on the others (a task is given up
only when more workers died running it than `distributed.scheduler.allowed-failures`, 3 by
default), so a killed worker loses nothing but time. The workers must run the same code (a
run is the same to the bit only with the same code): `Cluster` compares a digest of the
sources each worker imports with this process's and refuses a cluster that differs.

Each run is one task: the same function and arguments as `--jobs`, so a run's result is the
same to the bit wherever it runs (all its randomness comes from its seed); only its timings
differ. A task's key names its run (`csom-eval-<label>-<token>`), and results come back as
they finish (the progress line) and are put in label order. A run's figure is drawn on the
worker and sent back as PNG bytes, written here: a remote worker's disk is not ours.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import uuid
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import msg_defs
import sim_bridge
from csom_mapper.evaluation.errors import EvalError
from csom_mapper.evaluation.spec import SeedResult

__all__ = ['Cluster', 'ClusterSpec', 'code_fingerprint', 'parse_cluster']

#: The most worker processes `local:N` starts.
MAX_LOCAL_WORKERS = 64


class ClusterSpec(NamedTuple):
    """Where to run: `local` workers on this machine, or the scheduler at `address`."""

    local: int | None
    address: str | None


def parse_cluster(text: str) -> ClusterSpec:
    """`local:N` or `tcp://HOST:PORT`; EvalError naming the form otherwise, or the extra to
    install when dask distributed is missing (before any run, so it is a usage error)."""
    text = text.strip()
    _imports()
    if text.startswith('local:'):
        count = text[len('local:'):]
        if not count.isdigit() or not 1 <= int(count) <= MAX_LOCAL_WORKERS:
            raise EvalError(f'--cluster {text!r}: local:N wants N workers, 1 to '
                            f'{MAX_LOCAL_WORKERS}')
        return ClusterSpec(int(count), None)
    if text.startswith('tcp://'):
        host, sep, port = text[len('tcp://'):].rpartition(':')
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise EvalError(f'--cluster {text!r}: write tcp://HOST:PORT (a dask scheduler, '
                            'e.g. tcp://10.0.0.5:8786)')
        return ClusterSpec(None, text)
    raise EvalError(f'--cluster {text!r}: use local:N (N worker processes here) or '
                    'tcp://HOST:PORT (a running dask scheduler)')


def _imports() -> Any:
    """The distributed module, or EvalError naming the extra to install."""
    try:
        import distributed  # the optional `cluster` extra, needed only with --cluster
    except ImportError:
        raise EvalError('--cluster needs dask distributed: pip install csom_mapper[cluster]'
                        ) from None
    return distributed


def code_fingerprint() -> str:
    """A digest of the Python sources of csom_mapper, msg_defs and sim_bridge as the process
    it runs in imports them (on each worker, and here): equal digests, the same code."""
    digest = hashlib.sha256()
    packages = (Path(__file__).resolve().parents[1], *(Path(next(iter(p.__path__)))
                                                        for p in (msg_defs, sim_bridge)))
    for root in packages:
        for path in sorted(root.rglob('*.py')):
            digest.update(str(path.relative_to(root.parent)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _task(job: Callable[..., SeedResult], args: tuple[Any, ...],
          figure_name: str | None) -> tuple[SeedResult, bytes | None]:
    """One run on a worker: `job(*args, figure)` with the figure drawn into a temporary
    folder of the worker and returned as bytes (None: no figure wanted or drawn)."""
    if figure_name is None:
        return job(*args, None), None
    with tempfile.TemporaryDirectory(prefix='csom_eval_') as tmp:
        result = job(*args, tmp)
        path = Path(tmp) / figure_name
        return result, path.read_bytes() if path.is_file() else None


class Cluster:
    """An open cluster (a context manager): `local` workers started here, or a client of the
    scheduler at `address`; `run` runs a batch of runs on it."""

    def __init__(self, spec: ClusterSpec, *, connect_timeout: float = 10.0) -> None:
        self.spec = spec
        self.connect_timeout = connect_timeout
        self._distributed = _imports()
        self._cluster: Any = None
        self._client: Any = None

    def __enter__(self) -> Cluster:
        distributed, spec = self._distributed, self.spec
        try:
            if spec.local is not None:
                self._cluster = distributed.LocalCluster(
                    n_workers=spec.local, threads_per_worker=1, processes=True,
                    host='127.0.0.1', dashboard_address=None, scheduler_port=0,
                    worker_dashboard_address=None, silence_logs=40)
                self._client = distributed.Client(self._cluster)
            else:
                self._client = distributed.Client(spec.address,
                                                  timeout=f'{self.connect_timeout}s')
        except (OSError, TimeoutError, RuntimeError) as exc:  # a nanny that fails to start
            self.close()
            raise EvalError(f'--cluster {self.where}: cannot reach the cluster: {exc}'
                            ) from None
        here = code_fingerprint()
        there = set(self._client.run(code_fingerprint).values())
        if there - {here}:
            self.close()
            raise EvalError(f'--cluster {self.where}: its workers run other code (sources '
                            f'{", ".join(sorted(there))}, here {here}): install the same '
                            'csom_mapper on every worker, as the same code gives the same runs')
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def where(self) -> str:
        """The cluster as --cluster names it."""
        return f'local:{self.spec.local}' if self.spec.local is not None else str(
            self.spec.address)

    @property
    def client(self) -> Any:
        """The dask distributed Client (tests read its workers)."""
        return self._client

    def close(self) -> None:
        """Close the client, and the workers started here."""
        if self._client is not None:
            self._client.close()
            self._client = None
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def run(self, jobs: Sequence[tuple[Any, ...]], job: Callable[..., SeedResult],
            labels: Sequence[int], *, out_dir: str | None,
            progress: Callable[[int, int, SeedResult], None] | None = None,
            ) -> list[SeedResult]:
        """`job(*args, out_dir)` for every args of `jobs` on the cluster; by label. Each
        run's figure, `seed_<label>.png`, is written into `out_dir` here."""
        if self._client is None:
            raise EvalError('the cluster is closed')
        distributed = self._distributed
        token = uuid.uuid4().hex[:8]
        futures = {}
        for args, label in zip(jobs, labels, strict=True):
            name = None if out_dir is None else f'seed_{label}.png'
            future = self._client.submit(_task, job, args, name,
                                         key=f'csom-eval-{label}-{token}', pure=False)
            futures[future] = label
        results: list[SeedResult] = []
        for future in distributed.as_completed(list(futures)):
            label = futures[future]
            try:
                result, png = future.result()
            except distributed.client.FutureCancelledError as exc:
                raise EvalError(f'run {label}: cancelled on the cluster ({exc})') from None
            except distributed.scheduler.KilledWorker as exc:
                raise EvalError(f'run {label}: every worker that took it died ({exc})'
                                ) from None
            if png is not None and out_dir is not None:
                os.makedirs(out_dir, exist_ok=True)
                Path(out_dir, f'seed_{label}.png').write_bytes(png)
            results.append(result)
            if progress is not None:
                progress(len(results), len(jobs), result)
        order = list(labels)
        return sorted(results, key=lambda r: order.index(r.seed))
