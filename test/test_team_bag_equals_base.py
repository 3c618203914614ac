"""Live equals offline for a team: a bag of a team run (`csom simulate --robots 2`, every
namespace in it), merged offline by `csom team merge --bag`, is the team map a base builds
from the same robots as they map the run:

- in process, to the bit: the robots' maps every second as signed deltas through
  DeltaSender -> the lossy relay -> DeltaReceiver, merged by the base's TeamMerger every half
  second as team_node does;
- live: the bag played (bag_play) into a mapper_node in team mode per namespace, sending to a
  team_node; the base's team map (csom/get_graph) is the merged map file.

One simulated run for both (a module fixture). The figures are pinned: a change that moves
them changes the team run's map, and must say so here and in CHANGELOG.md.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import pytest
from ros_harness import BIN, MapperStatus, NodeProcess, TestClient, ros_env
from std_srvs.srv import Trigger

from csom_mapper.bags.reader import open_bag
from csom_mapper.cli import team_cmd
from csom_mapper.core.state import MapState
from csom_mapper.core.team_link import DeltaReceiver, DeltaSender
from csom_mapper.core.team_merge import TeamMap, shown_victims
from csom_mapper.core.team_radio import PRESETS, Relay
from csom_mapper.formats.io import read_json
from csom_mapper.formats.mapfile import encode_map, map_to_dict
from csom_mapper.pipeline.channels import bag_namespaces
from csom_mapper.pipeline.replay import ReplayConfig, ReplayResult, map_snapshots
from csom_mapper.pipeline.simulate import BAG_DIR, SimulateOptions, simulate

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
BASE = '/base'
# A robot's inputs by default (as test/test_live_equals_offline.py's), under its namespace.
INPUTS = ('/gps/fix', '/odom', '/imu/data', '/ir/front_0', '/ir/front_1', '/ir/front_2',
          '/ir/front_3', '/victim/detections', '/camera/camera_info')
KEY = b'the key of the team bag test 32b'
STEP_S = 0.1  # the radio's clock
DELTA_S, MERGE_S, ACK_S = 1.0, 0.5, 2.0  # mapper_node's team_period, team_node's periods
#: The pinned team map of the run below: nodes, edges, victims reported, and the robots' own
#: maps' nodes. Two victims since the team tours try every split of the goals
#: (sim_bridge/team.py, best_split): the paper world's two tours changed (18.1 and 11.9 m to
#: 16.0 and 14.1 m), and in its first 25 s robot 2 now reports a person too (one before).
#: 13 nodes and 13 edges (15 and 15 before, the robots' maps 13 and 11 nodes) since the fused
#: pose estimates the GPS bias's share (gps_share_window 100): the sim's fixes here are white,
#: so the share is estimated at 0 instead of the prior's 0.5, each robot's pose path changes,
#: and its map holds one waypoint fewer. 12 edges since an edge with an end that both robots'
#: nodes joined is left out where, between the merged positions, it crosses a wall either
#: robot saw (csom_mapper/core/team_merge.py).
PINNED = {'nodes': 13, 'edges': 12, 'victims': 2, 'robot_nodes': {'robot_1': 12,
                                                               'robot_2': 10}}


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


class TeamRun(NamedTuple):
    """The simulated team run, its robots, `csom team merge --bag`'s output folder, and each
    robot's replay (its map every second, and the replay's result)."""

    bag: Path
    robots: list[str]
    merged: Path
    snaps: dict[str, list[MapState]]
    replays: dict[str, ReplayResult]


@pytest.fixture(scope='module')
def team_run(tmp_path_factory: pytest.TempPathFactory) -> TeamRun:
    """A 25 s paper run of two robots, merged by `csom team merge --bag`, and replayed."""
    run = tmp_path_factory.mktemp('team_bag') / 'run'
    simulate(run, SimulateOptions(duration=25.0, seed=1, robots=2, start_delay=2.0))
    with open_bag(run / BAG_DIR) as reader:
        robots = bag_namespaces(sorted(reader.topics))
    assert robots == ['robot_1', 'robot_2']
    merged = run.parent / 'merged'
    assert team_cmd.run(argparse.Namespace(action='merge', maps=[], bag=str(run), out=merged,
                                           datum=None)) == 0
    snaps, replays = {}, {}
    for r in robots:
        snaps[r], replays[r] = map_snapshots(run / BAG_DIR, DELTA_S,
                                             ReplayConfig(namespace=r, figure=False))
    return TeamRun(run / BAG_DIR, robots, merged, snaps, replays)


def test_team_merge_of_the_team_bag_is_the_bases_team_map(team_run: TeamRun) -> None:
    out, robots, snaps = team_run.merged, team_run.robots, team_run.snaps
    base, team = _base_over_the_radio(snaps)
    for r in robots:  # each mirror is the robot's map csom team merge replayed, to the bit
        mirror = base.mirror(r)
        assert mirror is not None
        assert encode_map(map_to_dict(mirror)) == \
            (out / 'robots' / r / 'map.json').read_bytes(), r
    assert encode_map(map_to_dict(team.state)) == (out / 'map.json').read_bytes()

    figures = {'nodes': len(team.state.nodes), 'edges': len(team.state.edges),
               'victims': len(shown_victims(team)),
               'robot_nodes': {r: len(snaps[r][-1].nodes) for r in robots}}
    assert figures == PINNED


@pytest.mark.ros
def test_the_team_bag_played_live_builds_the_merged_team_map(team_run: TeamRun,
                                                             tmp_path: Path) -> None:
    """bag_play of the team bag into a mapper per namespace (config/mapper.yaml, team mode,
    a delta every half second, remapped straight to the base) and team_node: once every
    message is taken, the base's team map is the merged map file, every field of it."""
    offline = read_json(team_run.merged / 'map.json', what='map file', error=AssertionError)
    messages = {r: sum(res.session.received.values()) for r, res in team_run.replays.items()}
    robots = team_run.robots
    nodes = [NodeProcess(Path(sys.executable).name, [
        '-m', 'csom_mapper.ros.team_node', '--ros-args', '-r', f'__ns:={BASE}',
        '-p', f'robots:=[{",".join(robots)}]', '-p', 'ack_period:=0.5'], tmp_path / 'base.log')]
    for robot in robots:
        nodes.append(NodeProcess('mapper_node', [
            '--ros-args', '--params-file', str(REPO / 'config' / 'mapper.yaml'),
            '-r', f'__ns:=/{robot}', '-p', 'team:=true', '-p', 'team_period:=0.5',
            '-r', f'team/out:={BASE}/team/in', '-r', f'team/ack:={BASE}/team/ack',
            '-r', f'team/decisions:={BASE}/team/decisions'], tmp_path / f'{robot}.log'))
    client = TestClient()
    live: dict = {}

    def same() -> bool:
        res = client.call(Trigger, f'{BASE}/csom/get_graph', Trigger.Request(), timeout=30.0)
        live.clear()
        live.update(json.loads(res.message) if res.success else {})
        return live == offline

    try:
        play = subprocess.run(
            [str(BIN / 'bag_play'), str(team_run.bag), '--rate', '4', '--wait-for-subscribers',
             '--topics', *(f'/{r}{t}' for r in robots for t in INPUTS)],
            env=ros_env(), capture_output=True, text=True, timeout=180, check=False)
        assert play.returncode == 0, play.stdout[-3000:] + play.stderr[-3000:]
        for robot in robots:  # every message taken, the reorder window flushed
            MapperStatus(client, f'/{robot}').wait(
                lambda st, r=robot: st.received() == messages[r] and st.values['held'] == '0',
                30.0, f"{robot}'s {messages[robot]} messages applied")
        assert client.spin_until(same, 30.0), (len(live.get('nodes', ())),
                                               len(offline['nodes']))
    finally:
        client.close()
        codes = {n.log.stem: n.stop() for n in reversed(nodes)}
    assert codes == dict.fromkeys(codes, 0), {n.log.stem: n.output()[-2000:] for n in nodes}
