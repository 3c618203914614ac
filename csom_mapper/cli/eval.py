"""`csom eval`: the CSOM against the paper's SOM baseline and GNG, over seeded simulated runs.

`csom eval --scenario paper --seeds 0-9 --json --out DIR` simulates every seed, maps each run
with every method (csom-projected, csom-no-negative, csom-robot, csom-raw, som, gng) on the
same messages, and writes DIR/results.md (mean ± std over the seeds), DIR/results.json
(options, summary, every run's values) and a figure DIR/seed_<n>.png per run like the
paper's Fig. 3 (a: SOM, b: CSOM robot mode, c: CSOM projected).
The methods and every metric are defined in docs/evaluation.md.
With --json the last line printed is one JSON object:
{"scenario": ..., "seeds": [...], "methods": {"csom-robot": {"victim_error_m": ..., ...}, ...}}
with the means over the seeds (null where a metric does not apply).

`csom eval --bags RUN_DIR [RUN_DIR ...]` evaluates recorded runs instead of simulating: each
RUN_DIR is what `csom simulate --out RUN_DIR` writes. Its bag/ is read (no DDS) and fed to
the same methods and metrics, against its world.yaml and the true trajectory of its run.json;
the datum is run.json's (with --datum known). The output is the same, with scenario 'bags'
and as seeds the run.json seeds (the runs' indices 0..n-1 when those are not distinct); the
simulation options (--duration, --gps-noise, --gps-model, --gps-faults, --odom-faults,
--imu-faults, --ir-noise, --odometry, --odom-slip) do not apply, the runs' own are in
results.json. A missing or malformed world.yaml or run.json exits 2, a bag that cannot be
read exits 1.

`csom eval --sweep gps_noise=0.1,0.3,0.5,1.0` (or `odom_slip=0,0.02,0.05`) runs all of that
once per level, the level replacing --gps-noise (--odom-slip), with the same seeds at each
level (`csom_mapper.evaluation.sweep`). results.md has a section per level ("## gps_noise =
0.3"), results.json every run with its level, DIR/sweep_gps_noise.png each metric against
the level (a line per method) and DIR/gps_noise_0.3/seed_<n>.png the runs' figures. With
--json the last line is {"scenario": ..., "seeds": [...], "sweep": {"gps_noise": [levels]},
"methods": {"csom-robot": {"victim_error_m": [one mean per level], ...}, ...}}. A bad
sweep, or one with its own single option or with --bags, exits 2 before any run.

`--methods csom-projected,gng` runs and scores only those (csom-robot is mapped, unscored,
when som or gng need its samples); `--param NAME=VALUE` sets a CSOM parameter or a session
setting for every CSOM method (docs/evaluation.md). A bad one exits 2 before any run.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

from csom_mapper.bags.errors import BagError
from csom_mapper.core.params import CsomParams
from csom_mapper.evaluation.cluster import Cluster, parse_cluster
from csom_mapper.evaluation.errors import EvalError
from csom_mapper.evaluation.explored import mean_series
from csom_mapper.evaluation.recorded import load_bag_run
from csom_mapper.evaluation.runner import evaluate, evaluate_bags, evaluate_team
from csom_mapper.evaluation.simulated import sim_config
from csom_mapper.evaluation.spec import (
    BAGS_SCENARIO,
    CONTROLLERS,
    DATUMS,
    EXPLORATION_BASELINES,
    FIGURE_METHODS,
    GPS_FAULTS,
    GPS_MODELS,
    IMU_FAULTS,
    MAGNETOMETERS,
    METHODS,
    METRICS,
    ODOM_FAULTS,
    SCENARIOS,
    EvalOptions,
    SeedResult,
    parse_methods,
    parse_seeds,
)
from csom_mapper.evaluation.sweep import (
    METRIC_UNITS,
    SWEEP_PARAMS,
    Level,
    Sweep,
    check_sweep,
    evaluate_sweep,
    level_text,
    parse_sweep,
    sweep_document,
    sweep_json,
    sweep_series,
)
from csom_mapper.evaluation.table import (
    markdown_table,
    results_document,
    summarise,
    summary_json,
)
from csom_mapper.evaluation.team import (
    COMMS,
    TEAM_CONTROLLERS,
    TEAM_METHODS,
    TEAM_METRICS,
    TeamOptions,
)
from csom_mapper.formats.io import write_text_atomic
from csom_mapper.formats.plotting import save_series_figure, save_sweep_figure
from csom_mapper.pipeline.settings import nearest_name, settings_of

DEFAULT_SEEDS = '0-9'
#: The figure of explored_fraction over time, in --out, of an evaluation whose runs explore.
EXPLORED_FIGURE = 'explored_fraction.png'
_SOURCES = {'bags': '--bags', 'scenario': '--scenario', 'seeds': '--seeds'}


class _Source(argparse.Action):
    """Store the value; --bags together with --scenario or --seeds is a usage error (exit 2)."""

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: Any, option_string: str | None = None) -> None:
        setattr(namespace, self.dest, values)
        others = ('scenario', 'seeds') if self.dest == 'bags' else ('bags',)
        for other in others:
            if getattr(namespace, other, None) is not None:
                parser.error(f'argument {_SOURCES[self.dest]}: not allowed with argument '
                             f'{_SOURCES[other]}')


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of `csom eval`."""
    d = EvalOptions()
    parser.add_argument('--scenario', action=_Source, default=None,
                        help=f'world: {", ".join(SCENARIOS)} (paper = config/worlds/paper.yaml; '
                             'small/medium/large = generated 6x6/10x10/14x14 cells, world seed '
                             '= run seed; decoys = medium with 5 person-coloured decoys viewed '
                             'twice each; cluttered/cluttered-large = 10x10/14x14 cells whose '
                             'persons stand against walls, in corners, half behind rubble and '
                             'in narrowed corridors, with 5/8 decoys); default paper')
    parser.add_argument('--seeds', action=_Source, default=None,
                        help=f"run seeds: '0-9' (inclusive), '0,2,5', '3' (default "
                             f"{DEFAULT_SEEDS})")
    parser.add_argument('--bags', action=_Source, nargs='+', type=Path, default=None,
                        metavar='RUN_DIR',
                        help='evaluate these csom simulate runs (RUN_DIR/bag, world.yaml, '
                             'run.json) instead of simulating; not with --scenario/--seeds')
    parser.add_argument('--out', type=Path, default=Path('runs/eval'),
                        help='folder for results.md, results.json, seed_<n>.png '
                             '(default runs/eval)')
    parser.add_argument('--json', action='store_true',
                        help='print the summary as one JSON object on the last line')
    parser.add_argument('--duration', type=float, default=d.duration,
                        help=f'sim time cap per run, s (default {d.duration:g}; the run '
                             'ends when the scripted path does)')
    parser.add_argument('--gps-noise', type=float, default=None,
                        help='GPS noise scale, m (+-scale uniform, sigma gaussian; '
                             'default: the sim default 0.1)')
    parser.add_argument('--gps-model', choices=GPS_MODELS, default=d.gps_model,
                        help=f'GPS noise model (default {d.gps_model}, the paper)')
    parser.add_argument('--gps-faults', choices=GPS_FAULTS, default=d.gps_faults,
                        help="GPS errors beyond white noise: 'none' (default) or 'realistic' "
                             '(wandering bias, outlier jumps, NO_FIX dropouts)')
    parser.add_argument('--odom-faults', choices=ODOM_FAULTS, default=d.odom_faults,
                        help="wheel errors beyond white slip: 'none' (default) or 'realistic' "
                             '(unequal wheel radii, slip bursts)')
    parser.add_argument('--imu-faults', choices=IMU_FAULTS, default=d.imu_faults,
                        help="IMU errors: 'none' (default: true yaw plus white noise) or "
                             "'realistic' (an integrated MEMS gyro's drifting yaw)")
    parser.add_argument('--magnetometer', choices=MAGNETOMETERS, default=d.magnetometer,
                        help="the sim's magnetometer heading on imu/heading: 'none' (default) "
                             "or 'on' (a 9-axis IMU's heading, disturbed near steel; the "
                             'fused pose takes it gated)')
    parser.add_argument('--controller', choices=CONTROLLERS, default=d.controller,
                        help="who drives: 'path' (default: the scripted tour past the goals, "
                             "which knows where the victims are), 'frontier' (the goals of "
                             "the map the robot builds as it drives, from its own pose), "
                             "'grid-frontier' (the baseline: explore_lite's rule on an "
                             'occupancy grid of the same IR, the same controller) or '
                             "'explore' (the IR-only wanderer, for --duration)")
    parser.add_argument('--exploration-baselines', action='store_true',
                        help='with --controller frontier: also run, per seed, each exploration '
                             "baseline (grid-frontier, reactive: the 'explore' wanderer, and "
                             "scripted-oracle: the 'path' tour, which knows the goals), each "
                             'mapped by csom-projected and scored as a method of its name '
                             '(four runs per seed; docs/exploration.md)')
    parser.add_argument('--odometry', action=argparse.BooleanOptionalAction, default=d.odometry,
                        help='wheel odometry among the messages (default: on); the fused pose '
                             '(csom-projected, csom-no-negative, csom-robot) predicts with '
                             'it, so without it those map from GPS and yaw alone and score '
                             'far worse (edges through walls, nodes in obstacles)')
    parser.add_argument('--odom-slip', type=float, default=None,
                        help="wheel slip, std of each wheel's travel per step as a fraction "
                             'of it (default: the sim default 0.02)')
    parser.add_argument('--ir-noise', type=float, default=None,
                        help='IR range noise amplitude, m, uniform (default: the sim default '
                             '0.005)')
    parser.add_argument('--match-radius', type=float, default=d.match_radius,
                        help='a victim node farther than this (m) from its matched true '
                             f'victim is no match (default {d.match_radius:g})')
    parser.add_argument('--coverage-radius', type=float, default=d.coverage_radius,
                        help='the true path is covered within this distance (m) of a '
                             f'waypoint (default {d.coverage_radius:g})')
    parser.add_argument('--epochs', type=int, default=d.epochs,
                        help=f'SOM and GNG training epochs (default {d.epochs}, the paper)')
    parser.add_argument('--datum', choices=DATUMS, default=d.datum,
                        help="map datum: 'known' (the sim's entrance, default) or "
                             "'first-fix' (the live node's default)")
    parser.add_argument('--jobs', type=int, default=os.cpu_count() or 1,
                        help='parallel runs (default: the number of cores)')
    parser.add_argument('--cluster', default=None, metavar='local:N|tcp://HOST:PORT',
                        help='run the runs on a dask distributed cluster instead of --jobs: '
                             'local:N starts N worker processes here, tcp://HOST:PORT uses a '
                             'running scheduler (docs/evaluation.md); the results are the '
                             "same as --jobs 1's, timings aside")
    parser.add_argument('--robots', type=int, default=None, metavar='N',
                        help='evaluate a team of N robots in each world: each maps on board, '
                             'its map\'s deltas go over --comms to a base, whose team map is '
                             'scored (methods team, team-no-merge and central-raw; '
                             'docs/team.md); with --controller frontier each robot explores '
                             'its own map, the goals shared out at the base')
    parser.add_argument('--comms', choices=COMMS, default=None,
                        help="the team's link with --robots (default perfect): dropout (range "
                             'through walls with losses) or rendezvous (no link until the last '
                             '10 %% of the run)')
    parser.add_argument('--return-home', action='store_true',
                        help='with --robots: each robot\'s tour ends with the way back to the '
                             'entrance, bringing what it found back into range of the base '
                             '(for --comms dropout)')
    parser.add_argument('--goal-sharing', choices=('on', 'off'), default=None,
                        help='with --robots N --controller frontier: the goals shared out at '
                             "the base (on, the default) or each robot on its own map's goals "
                             'alone (off; docs/team.md)')
    parser.add_argument('--sweep', default=None, metavar='NAME=L1,L2,...',
                        help=f'evaluate at each level of one option, same seeds: NAME is '
                             f'{" or ".join(SWEEP_PARAMS)} (e.g. gps_noise=0.1,0.3,0.5,1.0); '
                             'replaces that option; a table per level and sweep_NAME.png')
    parser.add_argument('--no-figures', action='store_true',
                        help='skip the seed_<n>.png files (and sweep_NAME.png)')
    parser.add_argument('--methods', default=None, metavar='M1,M2,...',
                        help=f'run and score only these methods, of {", ".join(METHODS)} '
                             '(default all; a seed figure needs '
                             f'{", ".join(FIGURE_METHODS)})')
    parser.add_argument('--param', action='append', default=[], metavar='NAME=VALUE',
                        help='a CSOM parameter (`csom params`) or a session setting of every '
                             'CSOM method, e.g. --param obstacle_cell=0 --param '
                             'imu_mode=absolute; repeatable; the value is read as YAML')


def _number(text: str) -> float | str:
    """`text` as a float when it reads as one: YAML 1.1 takes '1e-5' (no dot) for a string."""
    try:
        return float(text)
    except ValueError:
        return text


def parse_params(items: list[str]) -> tuple[CsomParams, dict[str, Any]]:
    """--param NAME=VALUE items: the CsomParams and the session settings they give
    (EvalError naming a bad one)."""
    csom_names = {spec.name for spec in CsomParams.specs()}
    session_names = {spec.name for spec in settings_of('session')}
    csom: dict[str, Any] = {}
    session: dict[str, Any] = {}
    for item in items:
        name, sep, text = item.partition('=')
        name = name.strip()
        if not sep or not name:
            raise EvalError(f'--param {item!r}: write NAME=VALUE (e.g. obstacle_cell=0)')
        try:
            value = yaml.safe_load(text) if text.strip() else text
        except yaml.YAMLError:
            value = text
        if isinstance(value, str):
            value = _number(value)
        if name in csom_names:
            csom[name] = value
        elif name in session_names:
            session[name] = value
        else:
            near = nearest_name(name, sorted(csom_names | session_names))
            hint = f' (did you mean {near!r}?)' if near else ''
            raise EvalError(f'--param {name}: not a CSOM parameter or session setting{hint}; '
                            '`csom params` lists them')
    if 'victim_position_mode' in csom:
        raise EvalError('--param victim_position_mode: each CSOM method has its own')
    try:
        params = CsomParams().replace(**csom)
    except ValueError as exc:
        raise EvalError(f'--param: {exc}') from None
    return params, session


def _progress(done: int, total: int, result: SeedResult) -> None:
    width = 20
    bar = '#' * round(width * done / total)
    line = (f'csom eval: [{bar:<{width}}] {done}/{total} runs (seed {result.seed}: '
            f'{result.info["wall_s"]:.1f} s)')
    if sys.stderr.isatty():
        end = '\n' if done == total else ''
        print(f'\r{line}', end=end, file=sys.stderr, flush=True)
    else:
        print(line, file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> int:
    """Run the evaluation, print the table (and the JSON line), write the files."""
    bags: list[Path] | None = args.bags
    try:
        params, session = parse_params(args.param)
        options = EvalOptions(scenario=BAGS_SCENARIO if bags else args.scenario or 'paper',
                              duration=args.duration,
                              gps_noise=args.gps_noise, gps_model=args.gps_model,
                              gps_faults=args.gps_faults, odom_faults=args.odom_faults,
                              imu_faults=args.imu_faults, magnetometer=args.magnetometer,
                              ir_noise=args.ir_noise,
                              odometry=args.odometry, odom_slip=args.odom_slip,
                              match_radius=args.match_radius,
                              coverage_radius=args.coverage_radius, epochs=args.epochs,
                              datum=args.datum, params=params, session=session,
                              controller=args.controller,
                              exploration_baselines=args.exploration_baselines,
                              methods=METHODS if args.methods is None else
                              parse_methods(args.methods))
        if not bags and options.scenario == BAGS_SCENARIO:
            raise EvalError(f'scenario {BAGS_SCENARIO!r} needs --bags RUN_DIR [RUN_DIR ...] '
                            'instead of --scenario')
        if args.jobs < 1:
            raise EvalError(f'--jobs must be >= 1, got {args.jobs}')
        cluster = None if args.cluster is None else parse_cluster(args.cluster)
        team = _team_options(args, bags)
        sweep = None if args.sweep is None else parse_sweep(args.sweep)
        if sweep is not None and bags:
            raise EvalError('--sweep is for simulated runs, not --bags (their sim options '
                            'are fixed)')
        if sweep is not None:
            check_sweep(options, sweep)  # every level, before any run starts
        elif not bags:
            sim_config(options)  # refuse what the sim refuses before any run starts

        seeds_text = args.seeds or DEFAULT_SEEDS
        runs = [load_bag_run(path) for path in bags] if bags else []
        seeds = [] if bags else parse_seeds(seeds_text)
    except (EvalError, ValueError) as exc:  # SimConfigError is a ValueError
        print(f'csom eval: {exc}', file=sys.stderr)
        return 2
    except BagError as exc:
        print(f'csom eval: {exc}', file=sys.stderr)
        return 1
    out: Path = args.out
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f'csom eval: cannot create {out}: {exc.strerror}', file=sys.stderr)
        return 1
    if not args.no_figures and not set(FIGURE_METHODS) <= set(options.methods):
        print(f'csom eval: no seed figures: they draw {", ".join(FIGURE_METHODS)}, and '
              f'--methods runs {", ".join(options.methods)}', file=sys.stderr)
    figures = None if args.no_figures else out
    try:
        with contextlib.ExitStack() as stack:
            engine = None if cluster is None else stack.enter_context(Cluster(cluster))
            if sweep is not None:
                return _run_sweep(args, options, sweep, seeds, seeds_text, engine)
            if team is not None:
                return _run_team(args, options, team, seeds, seeds_text, engine)
            if bags:
                results = evaluate_bags(options, runs, out_dir=figures, workers=args.jobs,
                                        progress=_progress, cluster=engine)
                seeds = [r.seed for r in results]
            else:
                results = evaluate(options, seeds, out_dir=figures, workers=args.jobs,
                                   progress=_progress, cluster=engine)
    except BagError as exc:
        print(f'csom eval: {exc}', file=sys.stderr)
        return 1
    except (EvalError, ValueError, OSError) as exc:  # WorldError, SimConfigError are ValueErrors
        print(f'csom eval: {type(exc).__name__}: {exc}', file=sys.stderr)
        return 1
    methods = (*METHODS, *EXPLORATION_BASELINES)
    summary = summarise(results, methods=methods, metrics=options.scored_metrics)
    what = (f'{len(runs)} recorded runs (--bags)' if bags
            else f'scenario {options.scenario}, seeds {seeds_text} ({len(seeds)} runs)')
    wrote = '' if args.no_figures else f' and {len(results)} figures'
    if options.exploring and not args.no_figures:
        drawn = _explored_figure(out / EXPLORED_FIGURE, results, options.controller,
                                 f'{options.scenario}, seeds {seeds_text}')
        wrote += f', {out / EXPLORED_FIGURE}' if drawn else ''
    return _write_results(args, f'csom eval: {what}, mean ± std over the runs', summary,
                          results_document(options, seeds, results, methods=methods,
                                           metrics=options.scored_metrics),
                          summary_json(options.scenario, seeds, summary), wrote)


def _explored_figure(path: Path, results: list[SeedResult], controller: str,
                     what: str) -> bool:
    """explored_fraction.png: explored_fraction over sim time, the mean over the runs, a line
    per method (the methods of one run share one, named by its controller: 'frontier run:
    csom-projected'); False when no run has the series."""
    times, lines = mean_series([r.info for r in results])
    if not lines:
        return False
    lines = {name if name in EXPLORATION_BASELINES else f'{controller} run: {name}': values
             for name, values in lines.items()}
    save_series_figure(path, times=times, series=lines, x_label='sim time (s)',
                       y_label='explored_fraction (mean over the runs)',
                       title=f'explored_fraction over time: {what}')
    return True


def _write_results(args: argparse.Namespace, title: str,
                   summary: dict[str, dict[str, dict[str, float | int | None]]],
                   document: dict[str, Any], line: dict[str, Any], wrote: str = '') -> int:
    """results.md (the title and the summary's table) and results.json (`document`) in
    --out, the table printed, and with --json the JSON `line` last."""
    out: Path = args.out
    table = markdown_table(summary)
    write_text_atomic(out / 'results.md', f'# {title}\n\n{table}\n')
    write_text_atomic(out / 'results.json', json.dumps(document, indent=2) + '\n')
    print(title)
    print(table)
    print(f'wrote {out / "results.md"}, {out / "results.json"}{wrote}')
    if args.json:
        print(json.dumps(line))
    return 0


def _team_options(args: argparse.Namespace, bags: list[Path] | None) -> TeamOptions | None:
    """The team of --robots and --comms (None without --robots); EvalError for a team with
    --bags, --sweep, --methods, a controller not in TEAM_CONTROLLERS, or --comms alone."""
    if args.robots is None:
        for given, name in ((args.comms is not None, '--comms'),
                            (args.return_home, '--return-home'),
                            (args.goal_sharing is not None, '--goal-sharing')):
            if given:
                raise EvalError(f'{name} is for a team: give --robots N too')
        return None
    for given, name in ((bags, '--bags'), (args.sweep, '--sweep'), (args.methods, '--methods')):
        if given:
            raise EvalError(f'--robots evaluates a team on simulated runs with its own methods '
                            f'({", ".join(TEAM_METHODS)}): not with {name}')
    if args.controller not in TEAM_CONTROLLERS:
        raise EvalError(f'--robots drives each robot on its share of the scripted tour (path) '
                        f"or to its own map's frontier goals, shared out at the base "
                        f'(frontier): not with --controller {args.controller}')
    if args.exploration_baselines:
        raise EvalError('--exploration-baselines runs one robot: not with --robots (a '
                        "team's baselines are not built)")
    if args.return_home and args.controller != 'path':
        raise EvalError('--return-home ends the tours of a team: not with --controller '
                        f'{args.controller}')
    if args.goal_sharing is not None and args.controller != 'frontier':
        raise EvalError('--goal-sharing shares out the frontier goals: give --controller '
                        'frontier too')
    try:
        return TeamOptions(robots=args.robots, comms=args.comms or 'perfect',
                           return_home=args.return_home,
                           share_goals=args.goal_sharing != 'off')
    except EvalError:
        raise
    except ValueError as exc:  # SimConfigError of a robot count the sim refuses
        raise EvalError(f'--robots: {exc}') from None


def _run_team(args: argparse.Namespace, options: EvalOptions, team: TeamOptions,
              seeds: list[int], seeds_text: str, cluster: Cluster | None) -> int:
    """`run` with --robots: the team's runs, the table of its methods, the files."""
    try:
        results = evaluate_team(options, team, seeds, workers=args.jobs, progress=_progress,
                                cluster=cluster)
    except (EvalError, ValueError, OSError) as exc:
        print(f'csom eval: {type(exc).__name__}: {exc}', file=sys.stderr)
        return 1
    summary = summarise(results, methods=TEAM_METHODS, metrics=TEAM_METRICS)
    title = (f'csom eval: scenario {options.scenario}, seeds {seeds_text} ({len(seeds)} runs), '
             f'{team.robots} robots, comms {team.comms}'
             f'{", tours back to the entrance" if team.return_home else ""}, at the base; '
             'mean ± std over the runs')
    document = results_document(options, seeds, results, methods=TEAM_METHODS,
                                metrics=TEAM_METRICS)
    document['team'] = {'robots': team.robots, 'comms': team.comms,
                        'return_home': team.return_home,
                        **({'controller': 'frontier', 'goal_sharing': team.share_goals}
                           if options.controller == 'frontier' else {})}
    document['options']['methods'] = list(TEAM_METHODS)  # what ran, not the one-robot set
    line = summary_json(options.scenario, seeds, summary)
    line['team'] = document['team']
    return _write_results(args, title, summary, document, line)


def _level_progress(sweep: Sweep) -> Callable[[int, Level], None]:
    def report(index: int, level: Level) -> None:
        print(f'csom eval: {sweep.name} = {level_text(level)} ({index + 1} of '
              f'{len(sweep.levels)})', file=sys.stderr, flush=True)
    return report


def _run_sweep(args: argparse.Namespace, options: EvalOptions, sweep: Sweep, seeds: list[int],
               seeds_text: str, cluster: Cluster | None) -> int:
    """`run` with --sweep: every level, a table per level, the sweep figure, the JSON line."""
    out: Path = args.out
    try:
        results = evaluate_sweep(options, sweep, seeds, out_dir=None if args.no_figures else out,
                                 workers=args.jobs, progress=_progress,
                                 on_level=_level_progress(sweep), cluster=cluster)
    except (EvalError, ValueError, OSError) as exc:  # WorldError, SimConfigError are ValueErrors
        print(f'csom eval: {type(exc).__name__}: {exc}', file=sys.stderr)
        return 1
    summaries = [summarise(level_results) for level_results in results]
    what = (f'scenario {options.scenario}, seeds {seeds_text} ({len(seeds)} runs per level), '
            f'{sweep.name} over {len(sweep.levels)} levels')
    title = f'csom eval: {what}, mean ± std over the runs'
    sections = [f'## {sweep.name} = {level_text(level)}\n\n{markdown_table(summary)}'
                for level, summary in zip(sweep.levels, summaries, strict=True)]
    text = '\n\n'.join([f'# {title}', *sections])
    write_text_atomic(out / 'results.md', text + '\n')
    write_text_atomic(out / 'results.json',
                      json.dumps(sweep_document(options, sweep, seeds, results), indent=2) + '\n')
    figure = out / f'sweep_{sweep.name}.png'
    if not args.no_figures:
        save_sweep_figure(
            figure, levels=sweep.levels, series=sweep_series(summaries),
            panels={k: f'{k} ({METRIC_UNITS[k]})' for k in METRICS},
            x_label=f'{sweep.name} ({sweep.param.unit})',
            title=f'{what}; gps_model {options.gps_model}, gps_faults {options.gps_faults}')
    print(text)
    wrote = [str(out / 'results.md'), str(out / 'results.json')]
    if not args.no_figures:
        wrote.append(f'{figure} and {len(seeds) * len(sweep.levels)} seed figures')
    print(f'wrote {", ".join(wrote)}')
    if args.json:
        print(json.dumps(sweep_json(options.scenario, seeds, sweep, summaries)))
    return 0

