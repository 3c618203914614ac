"""Where a replay's time goes (docs/benchmarks.md): a bag's replay cut into its steps, each
timed alone in CPU time (the median of --repeats, after a warm-up), the plain way (rosbags
reads and decodes every message) beside the fast one (the bag read whole, the mapper's
types decoded flat: csom_mapper/bags/batch.py, fast_cdr.py), and the session's share split
by the code it runs (cProfile, so the shares, not the times, are what to read there;
'builtins' are the C functions they call: math, dict, struct, ...).

Usage (the venv's python, from the repository):
    python tools/replay_time.py BAG [--repeats 5]

A `csom simulate` run folder stands for its bag. Steps: open (the bag's metadata and index),
read (every message's bytes; fast: counted, the mapper's kept), decode (the mapper's topics),
session (the decoded messages into a MappingSession, flushed), and the whole replay.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import pstats
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from csom_mapper.bags.reader import open_bag
from csom_mapper.core.params import CsomParams
from csom_mapper.pipeline.replay import ReplayConfig, _pick_topics, replay, resolve_bag
from csom_mapper.pipeline.session import MappingSession

#: Where a function's own time counts in the session's split (the first prefix its file
#: path matches, else 'other').
PARTS = (('pose filter', 'csom_mapper/pipeline/pose_filter.py'),
         ('wall heading', 'csom_mapper/core/wall_heading.py'),
         ('odometry fields', 'csom_mapper/pipeline/twist_odometry.py'),
         ('session', 'csom_mapper/pipeline/session.py'),
         ('parsers', 'msg_defs/parsers.py'), ('parsers', 'msg_defs/pointcloud.py'),
         ('person model', 'msg_defs/person.py'),
         ('assembler', 'msg_defs/assembler.py'),
         ('map (core)', 'csom_mapper/core/'))


def _cpu(step: Callable[[], Any], repeats: int) -> float:
    """The median CPU seconds of `step` over `repeats` runs, after one untimed."""
    step()
    times = []
    for _ in range(repeats):
        t0 = time.process_time()
        step()
        times.append(time.process_time() - t0)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    """Print each step's CPU time, plain and fast, and the session's split."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('bag', type=Path)
    ap.add_argument('--repeats', type=int, default=5)
    args = ap.parse_args(argv)
    path = resolve_bag(args.bag)
    config = ReplayConfig(figure=False)
    with open_bag(path) as bag:
        mapping, free, _ = _pick_topics(bag, config, [], use_imu=False)
        duration = bag.duration_ns / 1e9
        raw = [m for m in bag.messages() if m.topic in mapping]
        decoders = {topic: bag.decoder(topic) for topic in mapping}
        plain_msgs = [bag.deserialize(m) for m in raw]

        def open_only() -> None:
            open_bag(path).close()

        def read_plain() -> None:
            for _ in bag.messages():
                pass

        def read_fast() -> None:
            if bag.read_batch(mapping) is None:
                raise SystemExit('the bag is not one the batch reader reads (read plain)')

        def decode_plain() -> None:
            for m in raw:
                bag.deserialize(m)

        def decode_fast() -> None:
            for m in raw:
                decoders[m.topic](m.rawdata)

        options = dataclasses.replace(config.session, free_space_from=free)
        feed = [(mapping[m.topic], msg) for m, msg in zip(raw, plain_msgs, strict=True)]

        def session() -> None:
            s = MappingSession(CsomParams(), options)
            for (channel, key), msg in feed:
                s.handle(channel, msg, key)
            s.flush()

        rows = [('open', _cpu(open_only, args.repeats), None),
                ('read', _cpu(read_plain, args.repeats), _cpu(read_fast, args.repeats)),
                ('decode', _cpu(decode_plain, args.repeats), _cpu(decode_fast, args.repeats)),
                ('session', _cpu(session, args.repeats), None)]
    whole_plain = _cpu(lambda: replay(path, None, dataclasses.replace(config, fast_read=False)),
                       args.repeats)
    whole_fast = _cpu(lambda: replay(path, None, config), args.repeats)
    print(f'{path}: {duration:.1f} s, {len(raw)} messages to the mapper; CPU ms, median of '
          f'{args.repeats}')
    print(f'{"step":10s} {"plain":>8s} {"fast":>8s}')
    for name, plain, fast in rows:
        print(f'{name:10s} {1e3 * plain:8.1f} {1e3 * (plain if fast is None else fast):8.1f}')
    print(f'{"replay":10s} {1e3 * whole_plain:8.1f} {1e3 * whole_fast:8.1f}   '
          f'({duration / whole_plain:.0f}x and {duration / whole_fast:.0f}x real time in CPU)')
    profile = cProfile.Profile()
    profile.enable()
    session()
    profile.disable()
    split: dict[str, float] = {}
    stats: Any = getattr(pstats.Stats(profile), 'stats')  # noqa: B009 (not in the stubs)
    for (filename, _, _), (_, _, own, _, _) in stats.items():
        where = filename.replace('\\', '/')
        part = next((name for name, prefix in PARTS if prefix in where),
                    'builtins' if where == '~' else 'other')
        split[part] = split.get(part, 0.0) + own
    total = sum(split.values())
    print('the session by own time (cProfile):',
          ', '.join(f'{name} {100 * t / total:.0f} %'
                    for name, t in sorted(split.items(), key=lambda kv: -kv[1])))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
