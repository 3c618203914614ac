"""`csom eval --bags`: recorded runs, each a `csom simulate --out RUN_DIR` folder, checked,
read (its bag/ without DDS, world.yaml, run.json's true path and datum) and scored by every
method (csom_mapper.evaluation.scoring) as a simulated run is."""

from __future__ import annotations

import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from csom_mapper.bags.errors import BagError
from csom_mapper.bags.reader import BagReader, open_bag
from csom_mapper.core.checks import check_datum, is_int
from csom_mapper.evaluation.errors import EvalError
from csom_mapper.evaluation.scoring import ROUTES, evaluate_messages
from csom_mapper.evaluation.spec import EvalOptions, SeedResult
from csom_mapper.pipeline.simulate import (
    BAG_DIR,
    RUN_FILE,
    WORLD_FILE,
    RunFileError,
    read_run_file,
)
from sim_bridge.world import load_world

__all__ = ['BagRun', 'bag_run_labels', 'evaluate_bag_run', 'load_bag_run']


@dataclass(frozen=True, slots=True)
class BagRun:
    """A `csom simulate --out RUN_DIR` folder, checked: its bag, world file and run.json facts.

    `seed` is run.json's seed (None if it has none), `datum` the sim's geodetic datum of the
    entrance, `path` the true (x, y) trajectory of run.json (10 Hz), `run_info` the rest of
    run.json (seed, options, counts, ...) without the trajectory.
    """

    run_dir: str
    bag: str
    world_file: str
    seed: int | None
    datum: tuple[float, float, float] | None
    path: tuple[tuple[float, float], ...]
    run_info: dict[str, Any]


def load_bag_run(run_dir: str | Path) -> BagRun:
    """Check a run folder (world.yaml, run.json with its trajectory, bag/) and load its facts.

    Raises EvalError (missing or malformed files; the world file is loaded to check it) and
    BagError (the bag does not open). Nothing is mapped here.
    """
    folder = Path(run_dir)
    if not folder.is_dir():
        raise EvalError(f'{folder}: no such run folder (expected the --out of csom simulate)')
    run_file = folder / RUN_FILE
    if not run_file.is_file():
        raise EvalError(f'{folder}: no {RUN_FILE} (the true trajectory of csom simulate)')
    try:
        doc, path = read_run_file(run_file)
    except RunFileError as exc:
        raise EvalError(str(exc)) from None
    if not path:
        raise EvalError(f'{run_file}: the trajectory is empty')
    options = doc.get('options')
    robots = options.get('robots', 1) if isinstance(options, dict) else 1
    if robots != 1:
        raise EvalError(f'{folder}: a team run of {robots} robots; csom eval scores the run of '
                        'one robot (map one with csom replay --namespace, all with csom team '
                        'merge --bag)')
    seed = doc.get('seed')
    if not is_int(seed) or seed < 0:
        seed = None
    try:
        datum = check_datum(doc.get('datum'))
    except ValueError as exc:
        raise EvalError(f'{run_file}: bad datum {doc.get("datum")!r} ({exc})') from None
    world_file = _in_run_folder(folder, run_file, doc, 'world_file', WORLD_FILE)
    if not world_file.is_file():
        raise EvalError(f'{folder}: no {world_file.name} (the world csom simulate ran)')
    try:
        load_world(world_file)
    except (OSError, ValueError) as exc:  # WorldError is a ValueError
        raise EvalError(f'{world_file}: {exc}') from None
    bag = _in_run_folder(folder, run_file, doc, 'bag', BAG_DIR)
    with open_bag(bag):  # BagError: missing, truncated, corrupt
        pass
    return BagRun(str(folder), str(bag), str(world_file), seed, datum, path, doc)


def _in_run_folder(folder: Path, run_file: Path, doc: dict[str, Any], key: str,
                   default: str) -> Path:
    """The file run.json names under `key`: inside the run folder, never a path elsewhere
    (a run folder is data: '../x' or '/x' in it must not make the evaluation read x)."""
    name = doc.get(key, default)
    inside = isinstance(name, str) and name not in ('', '.') and not Path(name).is_absolute() \
        and '..' not in Path(name).parts
    if not inside or not (folder / name).resolve().is_relative_to(folder.resolve()):
        raise EvalError(f'{run_file}: {key} {name!r} must name a file inside the run folder')
    return folder / name


def _bag_messages(bag: BagReader) -> Iterator[tuple[str, Any]]:
    """(topic, message) of the topics that feed the mapper, decoded, in log-time order."""
    topics = [t for t, spec in bag.topics.items() if not spec.skipped and t in ROUTES]
    decode = bag.deserialize
    for message in bag.messages(topics):
        yield message.topic, decode(message)


def evaluate_bag_run(options: EvalOptions, run: BagRun, label: int,
                     figure: str | Path | None = None) -> SeedResult:
    """Read one recorded run's bag, map it with every method, score each against its world
    file and run.json trajectory; optionally save its figure.

    The datum is run.json's with `datum='known'` (the sim's entrance), else the first fix.
    SOM and GNG are seeded with run.json's seed (`label` when it has none). Raises BagError
    when the bag is damaged or yields fewer messages than it lists.
    """
    wall_start = time.perf_counter()
    world = load_world(run.world_file)
    datum = run.datum if options.datum == 'known' else None
    if options.datum == 'known' and datum is None:
        raise EvalError(f'{run.run_dir}: run.json has no datum (use datum first-fix)')
    info: dict[str, Any] = {'run_dir': run.run_dir, 'run_seed': run.seed,
                            'sim_s': run.run_info.get('sim_seconds'),
                            'path_completed': run.run_info.get('ended') == 'controller done',
                            'run_options': run.run_info.get('options')}
    with open_bag(run.bag) as bag:
        result = evaluate_messages(_bag_messages(bag), world, run.path, options,
                                   seed=label if run.seed is None else run.seed, label=label,
                                   datum=datum, figure=figure, info=info)
        shortfall = bag.shortfall([t for t in bag.topics if t in ROUTES])
        if shortfall:
            raise BagError(shortfall)
        info['messages_read'] = bag.yielded_count  # of the mapper's topics
    result.info['wall_s'] = time.perf_counter() - wall_start
    return result


def bag_run_labels(runs: Sequence[BagRun]) -> list[int]:
    """The runs' names in results: their run.json seeds when all are distinct, else 0..n-1."""
    seeds = [r.seed for r in runs if r.seed is not None]
    if len(seeds) == len(runs) and len(set(seeds)) == len(seeds):
        return seeds
    return list(range(len(runs)))
