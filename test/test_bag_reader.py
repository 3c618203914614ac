"""BagReader on every real bag in shared/data/realbags, and on truncated and garbage files."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_typestore

from csom_mapper.bags.errors import BagError
from csom_mapper.bags.reader import BagReader, open_bag


@pytest.fixture(scope='module')
def realbags(shared_data: Path) -> Path:
    """The folder of real rosbag2 recordings (read only)."""
    return shared_data / 'realbags'


def _decode_all(bag: BagReader, topics: list[str] | None = None) -> int:
    n = 0
    for message in bag.messages(topics):
        bag.deserialize(message)
        n += 1
    return n


@pytest.mark.parametrize(
    ('folder', 'gps_count'),
    [('gps_nav_ws_bag_navsatfix', 107), ('gps_nav_ws_bag2_navsatfix', 124)],
)
def test_gps_bags_humble_navsatfix_and_unknown_type_skipped(
    realbags: Path, folder: str, gps_count: int, caplog: pytest.LogCaptureFixture
) -> None:
    """Humble from the sqlite3 schema table; /gps decodes; the Ackermann type is skipped."""
    with caplog.at_level('WARNING'), open_bag(realbags / folder) as bag:
        assert (bag.distro, bag.distro_source, bag.storage) == (
            'humble',
            'sqlite3 schema',
            'sqlite3',
        )
        assert bag.topics['/gps'].msgtype == 'sensor_msgs/msg/NavSatFix'
        fixes = [bag.deserialize(m) for m in bag.messages(['/gps'])]
        assert len(fixes) == gps_count == bag.topics['/gps'].listed
        assert all(-90 <= f.latitude <= 90 and f.position_covariance[0] > 0 for f in fixes)
        ackermann = bag.topics['/vehicle_command_ackermann']
        assert ackermann.skipped and 'no definition' in ackermann.skipped
        assert bag.skipped_types['ackermann_msgs/msg/AckermannDriveStamped'] == ackermann.listed > 0
        assert _decode_all(bag) == bag.listed_count - ackermann.listed
        assert bag.shortfall() is None
    assert any('ackermann_msgs/msg/AckermannDriveStamped' in r.message for r in caplog.records)


def test_epuck_range_decodes_only_with_humble_store(realbags: Path) -> None:
    """Humble's Range has no `variance`: the store must follow the bag, not default to Jazzy."""
    with open_bag(realbags / 'webots_epuck_range') as bag:
        assert bag.distro == 'humble'
        ranges = [bag.deserialize(m) for m in bag.messages(['/ps0'])]
        assert len(ranges) == bag.topics['/ps0'].listed == 809
        assert not hasattr(ranges[0], 'variance') and ranges[0].radiation_type == 1
        assert _decode_all(bag) == bag.listed_count - sum(bag.skipped_types.values())
        assert bag.shortfall() is None
        # The same bytes with the Jazzy store: a clear BagError, not a struct traceback.
        bag.typestore = get_typestore(Stores.ROS2_JAZZY)
        first = next(iter(bag.messages(['/ps0'])))
        with pytest.raises(BagError, match=r'cannot decode a sensor_msgs/msg/Range'):
            bag.deserialize(first)


def test_mcap_types_from_embedded_definitions(realbags: Path) -> None:
    """test_msgs is in no store: its types come from the MCAP schemas."""
    with open_bag(realbags / 'rosbag2_cdr_test_mcap') as bag:
        assert bag.storage == 'mcap' and bag.distro == 'jazzy'
        assert 'test_msgs/msg/BasicTypes' in bag.typestore.fielddefs
        assert _decode_all(bag) == bag.listed_count == 7
        assert not bag.skipped_types and bag.shortfall() is None


def test_talker_bag_lists_20_yields_0_and_says_so(realbags: Path) -> None:
    """metadata.yaml and the database disagree on QoS: the 0-of-20 must be detectable."""
    with open_bag(realbags / 'rosbag2_talker_sqlite3') as bag:
        assert bag.listed_count == 20
        assert _decode_all(bag) == 0
        counts = bag.counts()
        assert counts['/topic'].listed == 10 and counts['/topic'].yielded == 0
        short = bag.shortfall()
        assert short is not None and short.startswith('read 0 of 20 messages')


def test_open_storage_file_uses_its_folder(realbags: Path) -> None:
    """A .db3 file inside a bag folder opens the folder (metadata counts included)."""
    with open_bag(realbags / 'gps_nav_ws_bag_navsatfix' / 'bag_0.db3') as bag:
        assert bag.topics['/gps'].listed == 107


@pytest.mark.parametrize(
    ('folder', 'name', 'size'),
    [
        ('gps_nav_ws_bag_navsatfix', 'bag_0.db3', 500_000),
        ('rosbag2_cdr_test_mcap', 'cdr_test_0.mcap', 5_000),
    ],
)
def test_truncated_bag_gives_bag_error(
    realbags: Path, tmp_path: Path, folder: str, name: str, size: int
) -> None:
    """A truncated copy fails with a BagError naming the bag, not a library traceback."""
    copy = tmp_path / folder
    shutil.copytree(realbags / folder, copy)
    (copy / name).chmod(0o644)
    (copy / 'metadata.yaml').chmod(0o644)
    with (copy / name).open('r+b') as f:
        f.truncate(size)
    with pytest.raises(BagError, match=r'truncated or corrupt'), open_bag(copy) as bag:
        _decode_all(bag)


@pytest.mark.parametrize('name', ['garbage.db3', 'garbage.mcap'])
def test_garbage_file_gives_bag_error(tmp_path: Path, name: str) -> None:
    """Random bytes named like a bag are reported as such."""
    path = tmp_path / name
    path.write_bytes(bytes(range(256)) * 16)
    with pytest.raises(BagError, match=r'cannot open bag .*' + name):
        open_bag(path)


def test_bad_metadata_and_missing_path(tmp_path: Path) -> None:
    """Broken metadata.yaml and a missing path are BagErrors too."""
    (tmp_path / 'bad').mkdir()
    (tmp_path / 'bad' / 'metadata.yaml').write_text('rosbag2_bagfile_information: [1, 2\n')
    with pytest.raises(BagError, match=r'cannot open bag'):
        open_bag(tmp_path / 'bad')
    with pytest.raises(BagError, match=r'does not exist'):
        open_bag(tmp_path / 'nothere')
