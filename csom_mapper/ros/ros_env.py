"""DDS isolation for everything this project starts: loopback discovery, a domain of its own."""

from __future__ import annotations

import fcntl
import os
import shutil
import sys
import tempfile
from pathlib import Path
from typing import IO

# ROS_DOMAIN_ID 0..101 is safe with Fast DDS default ports; 0 is everyone's default: skip it.
_DOMAIN_RANGE = range(1, 102)
# 'FIRST-LAST': reserve only ids in this range (people sharing a machine split the ids).
DOMAIN_IDS_VAR = 'CSOM_DOMAIN_IDS'
_held: list[IO[str]] = []


def domain_range() -> range:
    """The ids reserve_domain_id may hand out: CSOM_DOMAIN_IDS ('170-179') or 1..101."""
    text = os.environ.get(DOMAIN_IDS_VAR, '').strip()
    if not text:
        return _DOMAIN_RANGE
    first, sep, last = text.partition('-')
    try:
        ids = range(int(first), int(last if sep else first) + 1)
    except ValueError:
        ids = range(0)
    if not ids or ids.start < 0 or ids.stop > 233:  # 232 is the highest id DDS allows
        raise RuntimeError(f"{DOMAIN_IDS_VAR} must be 'FIRST-LAST' within 0..232, got {text!r}")
    return ids


def reserve_domain_id() -> int:
    """Return a ROS_DOMAIN_ID no other process of this machine holds, and hold it until exit.

    Each id is an flock-ed file in the temp folder, so concurrent test runs and demos never
    share a domain (they would hear each other's topics).
    """
    lock_dir = Path(tempfile.gettempdir()) / 'csom_mapper_domains'
    lock_dir.mkdir(exist_ok=True)
    ids = domain_range()
    start = os.getpid() % len(ids)
    for k in range(len(ids)):
        domain = ids[(start + k) % len(ids)]
        handle = open(lock_dir / f'{domain}.lock', 'w')  # noqa: SIM115 - held until exit
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _held.append(handle)
        return domain
    raise RuntimeError(f'no free ROS_DOMAIN_ID in {ids.start}..{ids.stop - 1} on this machine')


def isolated_ros_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment for a child ROS process: loopback-only discovery and a reserved domain.

    An explicit ROS_DOMAIN_ID in `base` is kept (the user chose it); otherwise one is reserved.
    """
    env = dict(os.environ if base is None else base)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    if not env.get('ROS_DOMAIN_ID'):
        env['ROS_DOMAIN_ID'] = str(reserve_domain_id())
    return env


def join_user_graph(domain_id: int | None = None) -> str:
    """Set this process up to join the user's nodes (csom map, csom param); their domain id.

    The domain is `domain_id`, else ROS_DOMAIN_ID (0 when unset, as ROS's); discovery stays on
    localhost and Fast DDS is used unless the environment says otherwise (a robot on the
    network: ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET).
    """
    if domain_id is not None:
        os.environ['ROS_DOMAIN_ID'] = str(domain_id)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    return os.environ.get('ROS_DOMAIN_ID') or '0'


def find_executable(name: str) -> str:
    """A console script of this package: next to `csom` itself, in this Python's bin, or PATH."""
    for folder in (Path(sys.argv[0]).resolve().parent, Path(sys.executable).parent):
        candidate = folder / name
        if candidate.is_file():
            return str(candidate)
    found = shutil.which(name)
    if found is None:
        raise SystemExit(f'csom: cannot find the {name} executable (is the package installed?)')
    return found
