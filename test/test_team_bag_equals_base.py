"""Live equals offline for a team: a bag of a team run (`csom simulate --robots 2`, every
namespace in it), merged offline by `csom team merge --bag`, is to the bit the team map a base
builds from the same robots' deltas as they map the run, sent signed through
DeltaSender -> a lossy relay -> DeltaReceiver and merged by the base's TeamMerger every half
second, as team_node does.

In process and seconds long: the live half of the chain is held elsewhere (mapper_node fed a
bag builds `csom replay`'s map, test/test_live_equals_offline.py; team_node's base is this
DeltaReceiver and merge, test/test_team_live.py). The figures are pinned: a change that moves
them changes the team run's map, and must say so here and in CHANGELOG.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from csom_mapper.bags.reader import open_bag
from csom_mapper.cli import team_cmd
from csom_mapper.core.state import MapState
from csom_mapper.core.team_link import DeltaReceiver, DeltaSender
from csom_mapper.core.team_merge import TeamMap, shown_victims
from csom_mapper.core.team_radio import PRESETS, Relay
from csom_mapper.formats.mapfile import encode_map, map_to_dict
from csom_mapper.pipeline.channels import bag_namespaces
from csom_mapper.pipeline.replay import ReplayConfig, map_snapshots
from csom_mapper.pipeline.simulate import BAG_DIR, SimulateOptions, simulate

KEY = b'the key of the team bag test 32b'
STEP_S = 0.1  # the radio's clock
DELTA_S, MERGE_S, ACK_S = 1.0, 0.5, 2.0  # mapper_node's team_period, team_node's periods
#: The pinned team map of the run below: nodes, edges, victims reported, and the robots' own
#: maps' nodes.
PINNED = {'nodes': 15, 'edges': 15, 'victims': 1, 'robot_nodes': {'robot_1': 13,
                                                                  'robot_2': 11}}


def _base_over_the_radio(snaps: dict[str, list[MapState]]) -> tuple[DeltaReceiver, TeamMap]:
    """Each robot's map every DELTA_S (its snapshots in turn) as deltas through the `lossy`
    relay to a base that acks and merges as team_node does, until every packet is acked; the
    base and its last team map."""
    robots = list(snaps)
    senders = {r: DeltaSender(r, 7, key=KEY) for r in robots}
    base = DeltaReceiver(robots, key=KEY, base_epoch=3)
    radio = Relay(PRESETS['lossy'], seed=5)
    team: TeamMap | None = None
    dirty = False
    ends = max(len(s) for s in snaps.values()) * DELTA_S
    for k in range(100_000):
        now = k * STEP_S
        every = round(DELTA_S / STEP_S)
        if k % every == 0:
            turn = k // every
            for r in robots:
                if turn < len(snaps[r]):
                    senders[r].update(snaps[r][turn])
        for r in robots:
            for packet in senders[r].due(now):
                radio.send(now, r, packet)
        for d in radio.deliver(now):
            if d.uplink:
                receipt = base.receive(d.data)
                dirty |= receipt.outcome == 'applied'
                if receipt.ack is not None:
                    radio.send(now, d.robot, receipt.ack, uplink=False)
            else:
                senders[d.robot].on_ack(d.data)
        if k % round(ACK_S / STEP_S) == 0:
            for r, ack in base.acks().items():
                radio.send(now, r, ack, uplink=False)
        if dirty and k % round(MERGE_S / STEP_S) == 0:
            team, dirty = base.team_map(), False
        if now > ends and not dirty and not any(s.outbox for s in senders.values()):
            break
    assert team is not None and not dirty
    assert base.counts['duplicate'] > 0 and radio.counts['lost'] > 0, (base.counts, radio.counts)
    return base, team


def test_team_merge_of_the_team_bag_is_the_bases_team_map(tmp_path: Path) -> None:
    run = tmp_path / 'run'
    simulate(run, SimulateOptions(duration=25.0, seed=1, robots=2, start_delay=2.0))
    with open_bag(run / BAG_DIR) as reader:
        robots = bag_namespaces(sorted(reader.topics))
    assert robots == ['robot_1', 'robot_2']

    out = tmp_path / 'merged'
    assert team_cmd.run(argparse.Namespace(action='merge', maps=[], bag=str(run), out=out,
                                           datum=None)) == 0
    offline = (out / 'map.json').read_bytes()

    snaps = {r: map_snapshots(run / BAG_DIR, DELTA_S, ReplayConfig(namespace=r, figure=False)
                              )[0] for r in robots}
    base, team = _base_over_the_radio(snaps)
    for r in robots:  # each mirror is the robot's map csom team merge replayed, to the bit
        mirror = base.mirror(r)
        assert mirror is not None
        assert encode_map(map_to_dict(mirror)) == \
            (out / 'robots' / r / 'map.json').read_bytes(), r
    assert encode_map(map_to_dict(team.state)) == offline

    figures = {'nodes': len(team.state.nodes), 'edges': len(team.state.edges),
               'victims': len(shown_victims(team)),
               'robot_nodes': {r: len(snaps[r][-1].nodes) for r in robots}}
    assert figures == PINNED
