"""The team radio's protocol and link model (csom_mapper.core.team_link, team_radio,
csom_mapper.formats.team_files): every delta applied once and in order over a radio that
drops, reorders and duplicates; epochs never reuse a number; a restarted base catches up;
only the team's signed packets reach the mirror; the link model is seeded and does what its
docstring says."""

from __future__ import annotations

import dataclasses
import itertools
import json
import random
from collections.abc import Sequence
from pathlib import Path

import pytest
from team_runs import big_map, paper_snapshots

from csom_mapper.core.state import MapState
from csom_mapper.core.team_delta import MapDelta, SetEdge, encode
from csom_mapper.core.team_link import REJECTIONS, DeltaReceiver, DeltaSender, read_ack
from csom_mapper.core.team_merge import RobotMap, merge_maps
from csom_mapper.core.team_radio import PRESETS, LinkModel, Relay
from csom_mapper.formats.mapfile import encode_map, map_to_dict
from csom_mapper.formats.team_files import (
    TeamFileError,
    load_base,
    next_boot_epoch,
    read_link_schedule,
    read_team_key,
    save_base,
)

KEY = b'0123456789abcdef0123456789abcdef'
STEP = 0.1  # s between the loop's turns


def _bytes(state: MapState | None) -> bytes:
    assert state is not None
    return encode_map(map_to_dict(state))


class Team:
    """One robot, its base and the relay between them, run in STEP turns of sim time."""

    def __init__(self, model: LinkModel, *, seed: int = 1, key: bytes | None = KEY,
                 epoch: int = 1, robot: str = 'alpha', budget: int | None = None) -> None:
        self.key, self.robot, self.budget = key, robot, budget
        self.sender = DeltaSender(robot, epoch, key=key)
        self.base = DeltaReceiver([robot, 'bravo'], key=key)
        self.relay = Relay(model, seed=seed)
        self.t = 0.0
        self.ask_every = 2.0  # s: the base acks every robot (a link back is found at once)
        self.numbers: dict[tuple[int, int], bytes] = {}  # (epoch, seq) -> its payload

    def turn(self) -> None:
        for p in self.sender.due(self.t, self.budget):
            self.relay.send(self.t, self.robot, p)
            head = 6 + len(self.robot)
            self.numbers.setdefault((int.from_bytes(p[head:head + 4], 'little'),
                                     int.from_bytes(p[head + 4:head + 8], 'little')), p)
        for d in self.relay.deliver(self.t):
            if d.uplink:
                r = self.base.receive(d.data)
                assert r.outcome != 'rejected', r
                if r.ack is not None:
                    self.relay.send(self.t, d.robot, r.ack, uplink=False)
            elif d.robot == self.robot:
                assert self.sender.on_ack(d.data) or self.sender.counts['stale_acks']
        if self.t % self.ask_every < STEP / 2:
            for robot, ack in self.base.acks().items():
                self.relay.send(self.t, robot, ack, uplink=False)
        self.t = round(self.t + STEP, 9)

    def run(self, snaps: Sequence[MapState], seconds_each: float = 1.0) -> None:
        for s in snaps:
            self.sender.update(s)
            for _ in range(round(seconds_each / STEP)):
                self.turn()

    def settle(self, limit: float = 600.0) -> None:
        """Turn until the robot holds nothing unacknowledged (at most `limit` s)."""
        end = self.t + limit
        while (self.sender.outbox or self.relay.pending()) and self.t < end:
            self.turn()
        assert not self.sender.outbox, 'never acknowledged'


def test_perfect_link_mirrors_the_map_after_every_second() -> None:
    """A perfect link: after each second the base's mirror is the robot's map, to the bit."""
    team = Team(PRESETS['perfect'])
    for s in paper_snapshots():
        team.run([s])
        assert _bytes(team.base.mirror('alpha')) == _bytes(s)
    assert team.base.rejected == {} and team.sender.counts['resent'] == 0


@pytest.mark.parametrize('seed', [1, 2])
def test_loss_reorder_duplicates_and_resends_give_the_exact_mirror(seed: int) -> None:
    """30 % loss, 10 % duplicates, jitter 0.5 s (reordering): once acked, the mirror is the
    map; every packet applied once (duplicates counted, nothing rejected)."""
    team = Team(PRESETS['lossy'], seed=seed)
    snaps = paper_snapshots()
    team.run(snaps)
    team.settle()
    assert _bytes(team.base.mirror('alpha')) == _bytes(snaps[-1])
    assert team.base.counts['duplicate'] > 0 and team.sender.counts['resent'] > 0
    assert team.relay.counts['lost'] > 0
    assert team.base.counts['applied'] + team.base.counts['buffered'] \
        <= team.sender.next_seq + team.base.counts['superseded']


def test_large_map_packets_fit_the_radio_over_a_capped_link() -> None:
    """A 4,000-node map with 300 victims from a robot of a 32-byte name, signed: every
    packet at most 1,500 bytes with its header and tag; paced to the building preset's
    25,000 bytes/s, the victims are at the base well before the waypoints, and the mirror
    ends exact."""
    name = 'r' * 32
    state = big_map()
    model = dataclasses.replace(PRESETS['building'], range_m=None, loss=0.0)
    team = Team(model, robot=name, budget=2500)  # 25,000 bytes/s in turns of 0.1 s
    team.sender.update(state)
    assert len(team.sender.outbox) > 100
    assert max(len(o.data) for o in team.sender.outbox) <= 1500
    victims_at = None
    while team.base.mirror(name) is None and team.t < 120.0:
        team.turn()
        if victims_at is None and len(team.base.victims_under_way(name)) == len(state.victims):
            victims_at = team.t
    assert victims_at is not None and victims_at < team.t / 2
    assert _bytes(team.base.mirror(name)) == _bytes(state)


def test_a_link_down_for_minutes_catches_up_with_a_snapshot() -> None:
    """The link goes down at 5 s and back at 200 s: the robot's resends back off, its outbox
    is replaced by a full snapshot, and the base catches up to the exact map."""
    snaps = paper_snapshots()
    model = dataclasses.replace(PRESETS['rendezvous'], schedule={
        'alpha': ((0.0, 5.0), (200.0, 1000.0))})
    team = Team(model)
    team.run(snaps)  # 41 s, the link down from 5 s
    assert team.sender.outbox
    down_sent = team.sender.counts['sent'] + team.sender.counts['resent']
    while team.t < 200.0:
        team.turn()
    # backing off: far fewer transmissions than one per packet and turn
    assert team.sender.counts['sent'] + team.sender.counts['resent'] - down_sent < 400
    assert team.sender.counts['snapshots'] >= 2  # the first one, and the catch-up
    team.settle()
    assert _bytes(team.base.mirror('alpha')) == _bytes(snaps[-1])


def test_epoch_restart_never_reuses_a_number(tmp_path: Path) -> None:
    """A robot restarted from an older map: its new boot epoch (persisted) numbers afresh,
    no (epoch, sequence) ever names two payloads, and the base follows the new epoch."""
    epoch_file = tmp_path / 'boot_epoch'
    assert next_boot_epoch(epoch_file) == 0
    snaps = paper_snapshots()
    team = Team(PRESETS['perfect'], epoch=next_boot_epoch(epoch_file))
    team.run(snaps[:20])
    seen = dict(team.numbers)
    epoch = next_boot_epoch(epoch_file)
    assert epoch == 2 and epoch_file.read_text() == '2\n'
    team.sender = DeltaSender('alpha', epoch, key=KEY)  # a reboot: the map of 10 s ago on
    team.run(snaps[10:])
    for number, payload in team.numbers.items():
        assert seen.get(number, payload) == payload
    assert any(e == 2 for e, _ in team.numbers) and any(e == 1 for e, _ in team.numbers)
    assert _bytes(team.base.mirror('alpha')) == _bytes(snaps[-1])
    epoch_file.write_text('banana')
    with pytest.raises(TeamFileError, match='one integer'):
        next_boot_epoch(epoch_file)


def test_restarted_base_catches_up_from_its_autosave(tmp_path: Path) -> None:
    """The base autosaves at 15 s, dies at 25 s, restarts from the file with a new boot
    epoch: its acks show it behind, the robot resends or snapshots, the mirror is exact."""
    snaps = paper_snapshots()
    team = Team(PRESETS['lossy'], seed=3)
    team.run(snaps[:15])
    save_base(tmp_path / 'base.json', team.base)
    saved = team.base.mirror('alpha')
    team.run(snaps[15:25])
    team.base = load_base(tmp_path / 'base.json', ['alpha', 'bravo'], key=KEY, base_epoch=1)
    assert _bytes(team.base.mirror('alpha')) == _bytes(saved)
    team.run(snaps[25:])
    team.settle()
    assert _bytes(team.base.mirror('alpha')) == _bytes(snaps[-1])
    (tmp_path / 'bad.json').write_text(json.dumps({'schema': 'x'}))
    with pytest.raises(TeamFileError, match='autosave'):
        load_base(tmp_path / 'bad.json', ['alpha'])
    with pytest.raises(TeamFileError, match='boot epoch above'):
        load_base(tmp_path / 'base.json', ['alpha'], key=KEY, base_epoch=0)
    merged = team.base.team_map()
    assert merged is not None and len(merged.state.nodes) == len(snaps[-1].nodes)


def test_team_map_is_the_merge_of_the_mirrors() -> None:
    """Two robots' deltas, interleaved at the base: its team map is merge_maps of their maps
    (bravo's map growing at half alpha's pace)."""
    snaps = paper_snapshots()
    base = DeltaReceiver(['alpha', 'bravo'], key=KEY)
    alpha, bravo = DeltaSender('alpha', 4, key=KEY), DeltaSender('bravo', 9, key=KEY)
    for k, s in enumerate(snaps):
        alpha.update(s)
        bravo.update(snaps[k // 2])
        a, b = alpha.due(k), bravo.due(k)
        for p in [x for pair in itertools.zip_longest(b, a) for x in pair if x is not None]:
            r = base.receive(p)
            assert r.outcome == 'applied' and r.ack is not None
            assert (alpha if r.robot == 'alpha' else bravo).on_ack(r.ack)
    last_b = snaps[(len(snaps) - 1) // 2]
    want = merge_maps([RobotMap('alpha', snaps[-1]), RobotMap('bravo', last_b)])
    got = base.team_map()
    assert got is not None and _bytes(got.state) == _bytes(want.state)
    assert got.node_map == want.node_map


def _packets(key: bytes | None, robot: str = 'alpha') -> list[bytes]:
    sender = DeltaSender(robot, 7, key=key)
    for s in paper_snapshots()[:12]:
        sender.update(s)
    return sender.due(0.0)


def test_forged_unsigned_and_foreign_packets_are_rejected_and_counted() -> None:
    """A bad tag, another key, no tag, a robot not in the team: rejected with the reason,
    counted, the mirror untouched; the real packets then apply."""
    base = DeltaReceiver(['alpha'], key=KEY)
    good = _packets(KEY)
    forged = good[0][:-1] + bytes([good[0][-1] ^ 1])
    cases = [(forged, 'bad_tag'), (_packets(b'another key, 32 bytes long......')[0], 'bad_tag'),
             (_packets(None)[0], 'unsigned'), (_packets(KEY, 'mallory')[0], 'unknown_robot'),
             (good[0][:20], 'bad_tag'), (b'hello', 'malformed'),
             (b'CT\x09' + good[0][3:], 'version')]
    for data, reason in cases:
        r = base.receive(data)
        assert (r.outcome, r.reason, r.ack) == ('rejected', reason, None), r
    assert base.mirror('alpha') is None and sum(base.rejected.values()) == len(cases)
    assert base.rejected['bad_tag'] == 3
    for p in good:
        assert base.receive(p).outcome == 'applied'
    assert _bytes(base.mirror('alpha')) == _bytes(paper_snapshots()[11])


def _mutate(rng: random.Random, data: bytes) -> bytes:
    b = bytearray(data)
    how = rng.randrange(5)
    if how == 0:
        b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    elif how == 1:
        del b[rng.randrange(len(b)):]
    elif how == 2:
        b.insert(rng.randrange(len(b)), rng.randrange(256))
    elif how == 3:
        del b[rng.randrange(len(b))]
    else:
        k = rng.randrange(len(b) - 8)
        b[k:k + 8] = bytes([255] * 8) if rng.random() < 0.5 else b'\x00\x00\x00\x00\x00\x00\xf8\x7f'
    return bytes(b)


@pytest.mark.parametrize('key', [KEY, None])
def test_fuzzed_packets_never_raise_nor_reach_the_mirror_unverified(key: bytes | None) -> None:
    """400 seeded mutations of real packets (bit flips, truncation, insertions, NaN and
    0xff runs): none raises; with a key none is accepted and the mirror stays as it was;
    without one, the mirror stays a whole map. Acks likewise never raise."""
    rng = random.Random(20261224)
    snaps = paper_snapshots()
    sender = DeltaSender('alpha', 7, key=key)
    sender.update(snaps[5])
    first = sender.due(0.0)
    for s in snaps[6:12]:
        sender.update(s)
    later = sender.due(0.0)
    base = DeltaReceiver(['alpha'], key=key)
    for p in first:
        assert base.receive(p).outcome == 'applied'
    assert _bytes(base.mirror('alpha')) == _bytes(snaps[5])
    ack = base.ack('alpha')
    for _ in range(400):
        r = base.receive(_mutate(rng, rng.choice(first + later)))
        assert r.outcome != 'rejected' or r.reason in REJECTIONS
        if key is not None:
            assert r.outcome in ('rejected', 'duplicate'), r
        sender.on_ack(_mutate(rng, ack))
    if key is not None:
        assert _bytes(base.mirror('alpha')) == _bytes(snaps[5])
    else:
        _bytes(base.mirror('alpha'))  # still a whole map
    assert sum(base.rejected.values()) > 250


def test_acks_are_checked_and_ordered() -> None:
    """An ack for another robot, forged, or older than one taken is refused and counted."""
    base = DeltaReceiver(['alpha', 'bravo'], key=KEY)
    sender = DeltaSender('alpha', 0, key=KEY)
    sender.update(paper_snapshots()[0])
    old, new = base.ack('alpha'), base.ack('alpha')
    assert read_ack(new, KEY).number == 2
    assert sender.on_ack(new) and not sender.on_ack(old)
    assert not sender.on_ack(base.ack('bravo')) and not sender.on_ack(new[:-1] + b'\x00')
    assert sender.counts['stale_acks'] == 1 and sender.counts['rejected_other_robot'] == 1
    assert sender.counts['rejected_bad_tag'] == 1


def test_a_delta_that_does_not_fit_asks_for_a_full_one() -> None:
    """A signed delta whose edge names a node the map lacks: rejected as inconsistent, the
    mirror stays at the last whole map, the ack asks for a full delta, the robot sends one."""
    snaps = paper_snapshots()
    team = Team(PRESETS['perfect'])
    team.run(snaps[:5])
    sender = team.sender
    sender._queue(encode(MapDelta(False, (SetEdge(0, 999_999, 1),)), sender.chunk_limit),
                  start=False)
    before = sender.counts['snapshots']
    receipts = [team.base.receive(p) for p in sender.due(team.t)]
    assert [(r.outcome, r.reason) for r in receipts] == [('rejected', 'inconsistent')]
    assert _bytes(team.base.mirror('alpha')) == _bytes(snaps[4])
    assert receipts[0].ack is not None and read_ack(receipts[0].ack, KEY).need_full
    assert sender.on_ack(receipts[0].ack) and sender.counts['snapshots'] == before + 1
    team.run(snaps[5:8])
    team.settle()
    assert _bytes(team.base.mirror('alpha')) == _bytes(snaps[7])


def _times(model: LinkModel, sends: Sequence[tuple[float, int]], seed: int = 5,
           until: float = 100.0) -> list[tuple[float, int]]:
    relay = Relay(model, seed=seed)
    for t, n in sends:
        relay.send(t, 'alpha', bytes(n))
    return [(round(d.time, 9), len(d.data)) for d in relay.deliver(until)]


def test_link_loss_delay_and_seed() -> None:
    """Loss 20 % of 5,000 packets: 20 +- 1.5 % lost; the delay is exact; the same seed gives
    the same deliveries, another seed others."""
    model = LinkModel(loss=0.2, delay=0.25)
    sends = [(0.01 * k, 100) for k in range(5000)]
    got = _times(model, sends)
    assert abs(len(got) / 5000 - 0.8) < 0.015
    assert {round(t - 0.25, 6) for t, _ in got} <= {round(t, 6) for t, _ in sends}
    assert got == _times(model, sends) and got != _times(model, sends, seed=6)


def test_link_bandwidth_is_a_token_bucket() -> None:
    """5,000 bytes/s with a 3,000-byte bucket: ten 1,000-byte packets at t = 0 leave at 0,
    0, 0, then every 0.2 s, in order; a 6,000-byte queue holds the six that wait, the tenth
    is dropped."""
    model = LinkModel(bandwidth=5000.0, burst=3000, queue=10_000)
    got = _times(model, [(0.0, 1000)] * 10)
    assert [t for t, _ in got] == [0.0, 0.0, 0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4]
    relay = Relay(LinkModel(bandwidth=5000.0, burst=3000, queue=6000), seed=1)
    for _ in range(10):
        relay.send(0.0, 'alpha', bytes(1000))
    assert relay.counts['dropped_queue'] == 1 and len(relay.deliver(10.0)) == 9


def test_link_schedule_and_range_through_walls(tmp_path: Path) -> None:
    """A schedule file: packets in the up intervals pass, the others do not. Range 30 m with
    exponent 3 and 10 dB a wall: 25 m in a clear line passes, 35 m does not; through one wall
    the reach is 30 / 10 ** (1/3) = 13.9 m."""
    path = tmp_path / 'schedule.yaml'
    path.write_text('robots:\n  alpha: [[0, 1], [5, 6]]\n')
    schedule = read_link_schedule(path)
    assert schedule == {'alpha': ((0.0, 1.0), (5.0, 6.0))}
    model = dataclasses.replace(PRESETS['perfect'], schedule=schedule)
    got = _times(model, [(0.5, 1), (2.0, 2), (5.5, 3), (6.0, 4)])
    assert [n for _, n in got] == [1, 3]
    path.write_text('robots:\n  alpha: [[3, 1]]\n')
    with pytest.raises(TeamFileError, match='start < end'):
        read_link_schedule(path)
    where = {'near': (25.0, 0.0, 0.0), 'far': (35.0, 0.0, 0.0), 'walled': (13.0, 0.0, 0.0),
             'walled_far': (14.5, 0.0, 0.0)}
    relay = Relay(LinkModel(range_m=30.0), seed=1, position=lambda r, t: where[r],
                  walls=lambda p, q: 1.0 if p[0] < 20.0 else 0.0)
    for robot in where:
        relay.send(0.0, robot, b'x')
    assert sorted(d.robot for d in relay.deliver(1.0)) == ['near', 'walled']
    assert abs(LinkModel(range_m=30.0).reach(1.0) - 13.925) < 1e-3


def test_team_key_file(tmp_path: Path) -> None:
    """The key file's bytes; a short one is refused."""
    (tmp_path / 'key').write_bytes(KEY)
    assert read_team_key(tmp_path / 'key') == KEY
    (tmp_path / 'short').write_bytes(b'abc')
    with pytest.raises(TeamFileError, match='at least 16'):
        read_team_key(tmp_path / 'short')


def test_a_base_whose_robots_have_no_datum_yet_has_no_team_map() -> None:
    """A robot's first map, before its first fix, has no datum: the base shows no team map
    (None) rather than failing, and has one as soon as a map with a datum arrives."""
    snaps = paper_snapshots()
    first = snaps[0]._replace(datum=None)
    base = DeltaReceiver(['alpha'])
    sender = DeltaSender('alpha', 1)
    sender.update(first)
    for p in sender.due(0.0):
        assert base.receive(p).outcome == 'applied'
    assert base.mirror('alpha') is not None and base.team_map() is None
    sender.update(snaps[-1])
    for p in sender.due(1.0):
        base.receive(p)
    got = base.team_map()
    assert got is not None and got.state.datum == snaps[-1].datum
