"""What the team radio carries for one robot (docs/team.md): a run's map deltas against the
raw sensor topics of the same run, in bytes per minute.

The run is `csom simulate` (a world, a seed, GPS noise, the rest the defaults), replayed
with the defaults (`csom replay`'s code); the map is taken every `--every` s of bag time,
each snapshot diffed against the one before and encoded as the robot's DeltaSender sends
it (csom_mapper/core/team_link.py: 1,500-byte packets with their header and, with
`--key`, a 32-byte tag), over a perfect link and over the `lossy` preset (resends and
snapshots included), until every packet is acknowledged. The sensor side is the bag's raw
CDR message sizes per topic (not /clock nor the sim's ground truth), all of them and the
ones the mapper reads.

Usage (the venv's python, from the repository):
    python tools/team_traffic.py [--world paper] [--seed 1] [--gps-noise 0.3] [--every 1]
        [--duration 120] [--key] [--out runs/team_traffic]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path
from typing import Any

from csom_mapper.bags.reader import open_bag
from csom_mapper.core.state import MapState
from csom_mapper.core.team_delta import MapDelta, diff_states, encode
from csom_mapper.core.team_link import DeltaReceiver, DeltaSender
from csom_mapper.core.team_radio import PRESETS, Relay
from csom_mapper.pipeline.replay import ReplayConfig, map_snapshots
from csom_mapper.pipeline.simulate import BAG_DIR, SimulateOptions, simulate

#: What the mapper reads of a sim bag by default (the fused pose's inputs, IR, detections).
MAPPER_TOPICS = ('/gps/fix', '/odom', '/imu/data', '/ir/front_0', '/ir/front_1', '/ir/front_2',
                 '/ir/front_3', '/victim/detections', '/camera/camera_info')
NOT_SENSORS = ('/clock', '/sim/ground_truth')
KEY = b'team traffic measurement key 32b'


def snapshots(bag: Path, every_s: float) -> tuple[list[MapState], float]:
    """The map every `every_s` s of bag time (and at the end), and the bag's duration (s)."""
    snaps, result = map_snapshots(bag, every_s, ReplayConfig())
    return snaps, result.report['duration_s']


def radio_bytes(snaps: list[MapState], every_s: float, model: str,
                key: bytes | None) -> dict[str, int]:
    """Bytes the robot transmits (and the base's acks) for the snapshots over a link."""
    sender = DeltaSender('alpha', 1, key=key)
    base = DeltaReceiver(['alpha'], key=key)
    relay = Relay(PRESETS[model], seed=1)
    up = down = biggest = 0
    t, step = 0.0, 0.1
    turns = round(every_s / step)

    def turn() -> None:
        nonlocal up, down, biggest, t
        for p in sender.due(t):
            up += len(p)
            biggest = max(biggest, len(p))
            relay.send(t, 'alpha', p)
        for d in relay.deliver(t):
            if d.uplink:
                ack = base.receive(d.data).ack
                if ack is not None:
                    down += len(ack)
                    relay.send(t, 'alpha', ack, uplink=False)
            else:
                sender.on_ack(d.data)
        t = round(t + step, 9)

    for s in snaps:
        sender.update(s)
        for _ in range(turns):
            turn()
    while sender.outbox or relay.pending():
        turn()
    assert base.mirror('alpha') == snaps[-1], 'the mirror is not the map'
    return {'uplink_bytes': up, 'downlink_bytes': down, 'packets': sender.counts['sent'],
            'resent': sender.counts['resent'], 'snapshots': sender.counts['snapshots'],
            'largest_packet': biggest}


def main(argv: list[str] | None = None) -> int:
    """Run, measure, print the table (and write OUT/traffic.json)."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--world', default='paper')
    ap.add_argument('--seed', type=int, default=1)
    ap.add_argument('--gps-noise', type=float, default=0.3)
    ap.add_argument('--duration', type=float, default=120.0)
    ap.add_argument('--every', type=float, default=1.0)
    ap.add_argument('--key', action='store_true', help='sign every packet (32-byte tags)')
    ap.add_argument('--out', type=Path, default=Path('runs/team_traffic'))
    args = ap.parse_args(argv)
    run = args.out / f'{args.world}_seed{args.seed}'
    if not (run / BAG_DIR / 'metadata.yaml').is_file():
        simulate(run, SimulateOptions(world=args.world, seed=args.seed,
                                      gps_noise=args.gps_noise, duration=args.duration))
    snaps, duration = snapshots(run / BAG_DIR, args.every)
    minutes = duration / 60.0
    sizes: Counter[str] = Counter()
    with open_bag(run / BAG_DIR) as bag:
        for m in bag.messages():
            sizes[m.topic] += len(m.rawdata)
    sensors = sum(n for t, n in sizes.items() if t not in NOT_SENSORS)
    mapper = sum(sizes[t] for t in MAPPER_TOPICS)
    key = KEY if args.key else None
    deltas = 0
    by_item: Counter[str] = Counter()
    for a, b in zip([None, *snaps[:-1]], snaps, strict=True):
        delta = diff_states(a, b)
        deltas += sum(len(c) for c in encode(delta))
        for item in delta.items:
            by_item[type(item).__name__] += len(encode(MapDelta(False, (item,)))[0]) - 2
    full = sum(len(c) for c in encode(diff_states(None, snaps[-1])))
    out: dict[str, Any] = {'run': str(run), 'duration_s': duration, 'snapshots': len(snaps),
           'nodes': len(snaps[-1].nodes), 'victims': len(snaps[-1].victims),
           'sensor_bytes_per_min': round(sensors / minutes),
           'mapper_input_bytes_per_min': round(mapper / minutes),
           'delta_payload_bytes': deltas,
           'delta_payload_bytes_per_min': round(deltas / minutes),
           'payload_bytes_by_item': dict(by_item.most_common()),
           'final_full_snapshot_bytes': full,
           'topics_bytes_per_min': {t: round(n / minutes) for t, n in sorted(sizes.items())}}
    for model in ('perfect', 'lossy'):
        r = radio_bytes(snaps, args.every, model, key)
        out[model] = {**r, 'uplink_bytes_per_min': round(r['uplink_bytes'] / minutes),
                      'ratio_to_sensors': round(r['uplink_bytes'] / sensors, 5),
                      'ratio_to_mapper_inputs': round(r['uplink_bytes'] / mapper, 5)}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'traffic.json').write_text(json.dumps(out, indent=1) + '\n')
    print(json.dumps(out, indent=1))
    return 0


if __name__ == '__main__':
    sys.exit(main())
