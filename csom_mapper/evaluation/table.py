"""`csom eval`'s summaries: per method and metric the mean and population std over the runs
where the metric is defined, the results.md table, the --json line and results.json."""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import asdict
from typing import Any, Final

from csom_mapper.evaluation.spec import METHODS, METRICS, EvalOptions, SeedResult

__all__ = ['markdown_table', 'results_document', 'summarise', 'summary_json']


def summarise(results: Sequence[SeedResult], *, methods: Sequence[str] = METHODS,
              metrics: Sequence[str] = METRICS,
              ) -> dict[str, dict[str, dict[str, float | int | None]]]:
    """method -> metric -> {mean, std, n}: over the runs where the metric is defined; the
    methods the runs scored (EvalOptions.methods), in the order of `methods` (a team's
    evaluation gives its own methods and metrics, csom_mapper/evaluation/team.py)."""
    out: dict[str, dict[str, dict[str, float | int | None]]] = {}
    for method in [m for m in methods if results and all(m in r.methods for r in results)]:
        out[method] = {}
        for metric in metrics:
            values = [r.methods[method][metric] for r in results]
            defined = [float(v) for v in values if v is not None]
            out[method][metric] = {
                'mean': statistics.fmean(defined) if defined else None,
                'std': statistics.pstdev(defined) if defined else None,
                'n': len(defined),
            }
    return out


def summary_json(scenario: str, seeds: Sequence[int],
                 summary: dict[str, dict[str, dict[str, float | int | None]]]) -> dict[str, Any]:
    """The `--json` line: means over the seeds, None where not applicable."""
    return {'scenario': scenario, 'seeds': list(seeds),
            'methods': {m: {k: v['mean'] for k, v in summary[m].items()} for m in summary}}


_DIGITS: Final = {'victim_error_m': 3, 'recall': 2, 'false_victims': 1, 'decoys_reported': 1,
                  'missed_persons': 1,
                  'time_to_inactive_s': 1, 'time_to_all_victims_s': 1,
                  'coverage': 3,
                  'invalid_edges': 1, 'edges_through_walls': 1, 'nodes_in_obstacles': 1,
                  'components': 1, 'reachable': 2, 'route_ratio': 2, 'driven_route_ratio': 2,
                  'us_per_obs': 1,
                  'train_s': 3,
                  # a run that explores (csom_mapper/evaluation/explored.py)
                  'path_length_m': 1, 'explored_fraction': 3,
                  # a team's (csom_mapper/evaluation/team.py)
                  'duplicate_reports': 2, 'report_latency_p50_s': 2, 'report_latency_p95_s': 2,
                  'bytes_per_robot_min': 0, 'raw_bytes_per_robot_min': 0,
                  'raw_to_team_ratio': 1}


def _formatted(value: float | int | None, digits: int) -> str:
    return '—' if value is None else f'{value:.{digits}f}'


def markdown_table(summary: dict[str, dict[str, dict[str, float | int | None]]]) -> str:
    """One row per method, one column per metric (the summary's): mean ± std over the seeds
    ('—' = n/a)."""
    metrics = list(next(iter(summary.values()))) if summary else list(METRICS)
    lines = ['| method | ' + ' | '.join(metrics) + ' |',
             '|---|' + '---:|' * len(metrics)]
    for method in summary:
        cells = []
        for metric in metrics:
            s = summary[method][metric]
            digits = _DIGITS[metric]
            if s['mean'] is None:
                cells.append('—')
            else:
                cell = f'{_formatted(s["mean"], digits)} ± {_formatted(s["std"], digits)}'
                n_runs = max(summary[method][k]['n'] or 0 for k in metrics)
                if s['n'] != n_runs:
                    cell += f' (n={s["n"]})'
                cells.append(cell)
        lines.append(f'| {method} | ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def results_document(options: EvalOptions, seeds: Sequence[int],
                     results: Sequence[SeedResult], *, methods: Sequence[str] = METHODS,
                     metrics: Sequence[str] = METRICS) -> dict[str, Any]:
    """results.json: options, the summary (mean, std, n) and every run's values."""
    opts = asdict(options)
    opts['params'] = asdict(options.params)
    return {
        'scenario': options.scenario,
        'seeds': list(seeds),
        'options': opts,
        'summary': summarise(results, methods=methods, metrics=metrics),
        'runs': [{'seed': r.seed, 'methods': r.methods, 'info': r.info} for r in results],
    }
