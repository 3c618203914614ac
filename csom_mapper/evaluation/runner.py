"""`csom eval`'s many runs: every seed (or recorded run) in worker processes, by seed.

One run is simulated in csom_mapper.evaluation.simulated or read in
csom_mapper.evaluation.recorded, then scored in csom_mapper.evaluation.scoring; the table
and results.json come from csom_mapper.evaluation.table. What is run and measured is in
docs/evaluation.md.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from csom_mapper.evaluation.cluster import Cluster
from csom_mapper.evaluation.errors import EvalError
from csom_mapper.evaluation.recorded import BagRun, bag_run_labels, evaluate_bag_run
from csom_mapper.evaluation.simulated import evaluate_seed
from csom_mapper.evaluation.spec import BAGS_SCENARIO, EvalOptions, SeedResult
from csom_mapper.evaluation.team import TeamOptions, evaluate_team_seed

__all__ = ['evaluate', 'evaluate_bags', 'evaluate_team']


def _run_one(options: EvalOptions, seed: int, out_dir: str | None) -> SeedResult:
    figure = None if out_dir is None else Path(out_dir) / f'seed_{seed}.png'
    return evaluate_seed(options, seed, figure)


def _run_team(options: EvalOptions, team: TeamOptions, seed: int,
              _out_dir: str | None) -> SeedResult:
    """One team run (no figure: a team's is not drawn yet)."""
    return evaluate_team_seed(options, team, seed)


def _run_bag(options: EvalOptions, run: BagRun, label: int, out_dir: str | None) -> SeedResult:
    figure = None if out_dir is None else Path(out_dir) / f'seed_{label}.png'
    return evaluate_bag_run(options, run, label, figure)


def _run_all(jobs: Sequence[tuple[Any, ...]], job: Callable[..., SeedResult], labels: list[int],
             workers: int,
             progress: Callable[[int, int, SeedResult], None] | None) -> list[SeedResult]:
    """`job(*args)` for every args of `jobs`, in `workers` spawned processes; by label."""
    results: list[SeedResult] = []
    workers = max(1, min(int(workers), len(jobs)))
    if workers == 1:
        for args in jobs:
            results.append(job(*args))
            if progress is not None:
                progress(len(results), len(jobs), results[-1])
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context('spawn')) as pool:
            futures = [pool.submit(job, *args) for args in jobs]
            for future in as_completed(futures):
                results.append(future.result())
                if progress is not None:
                    progress(len(results), len(jobs), results[-1])
    return sorted(results, key=lambda r: labels.index(r.seed))


def evaluate(options: EvalOptions, seeds: Sequence[int], *, out_dir: str | Path | None = None,
             workers: int = 1,
             progress: Callable[[int, int, SeedResult], None] | None = None,
             cluster: Cluster | None = None) -> list[SeedResult]:
    """Every seed, in `workers` processes (spawned: one PyBullet client each), or on
    an open `cluster` (csom_mapper/evaluation/cluster.py); by seed."""
    if not seeds:
        raise EvalError('no seeds to run')
    if options.scenario == BAGS_SCENARIO:
        raise EvalError(f'scenario {BAGS_SCENARIO!r} is for recorded runs (evaluate_bags)')
    out = None if out_dir is None else str(out_dir)
    if cluster is not None:
        return cluster.run([(options, seed) for seed in seeds], _run_one, list(seeds),
                           out_dir=out, progress=progress)
    return _run_all([(options, seed, out) for seed in seeds], _run_one, list(seeds), workers,
                    progress)


def evaluate_bags(options: EvalOptions, runs: Sequence[BagRun], *,
                  out_dir: str | Path | None = None, workers: int = 1,
                  progress: Callable[[int, int, SeedResult], None] | None = None,
                  cluster: Cluster | None = None) -> list[SeedResult]:
    """Every recorded run (see `load_bag_run`), in `workers` processes or on `cluster` (the
    bags must be at the same paths on its workers); in the runs' order.

    Results are named by `bag_run_labels` (run.json seeds, or indices).
    """
    if not runs:
        raise EvalError('no runs to evaluate')
    out = None if out_dir is None else str(out_dir)
    labels = bag_run_labels(runs)
    if cluster is not None:
        return cluster.run([(options, run, label) for run, label in
                            zip(runs, labels, strict=True)], _run_bag, labels, out_dir=out,
                           progress=progress)
    return _run_all([(options, run, label, out) for run, label in zip(runs, labels, strict=True)],
                    _run_bag, labels, workers, progress)


def evaluate_team(options: EvalOptions, team: TeamOptions, seeds: Sequence[int], *,
                  workers: int = 1,
                  progress: Callable[[int, int, SeedResult], None] | None = None,
                  cluster: Cluster | None = None) -> list[SeedResult]:
    """Every seed as a team's run (csom_mapper/evaluation/team.py), in `workers` processes
    or on `cluster`; by seed."""
    if not seeds:
        raise EvalError('no seeds to run')
    if options.scenario == BAGS_SCENARIO:
        raise EvalError('a team is evaluated on simulated runs, not --bags')
    if cluster is not None:
        return cluster.run([(options, team, seed) for seed in seeds], _run_team, list(seeds),
                           out_dir=None, progress=progress)
    return _run_all([(options, team, seed, None) for seed in seeds], _run_team, list(seeds),
                    workers, progress)
