"""A recorder that falls behind the sim (a busy machine stalls its process) loses nothing:
the sim's reliable publishers keep enough history for DDS to resend what it missed."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import pytest
from ros_harness import NodeProcess

from csom_mapper.bags.reader import open_bag

pytestmark = [pytest.mark.ros, pytest.mark.slow]

TOPICS = ['/clock', '/gps/fix', '/odom', '/imu/data', '/victim/detections',
          '/camera/camera_info', *(f'/ir/front_{i}' for i in range(4))]


def _wait_for(proc: NodeProcess, text: str, timeout: float) -> None:
    end = time.monotonic() + timeout
    while text not in proc.output():
        assert time.monotonic() < end, f'no {text!r} within {timeout} s:\n{proc.output()}'
        time.sleep(0.02)


def test_a_recorder_stalled_for_a_second_loses_no_message(tmp_path: Path) -> None:
    """bag_record stopped (SIGSTOP) for 1 s while the sim runs at 8x (800 steps): once it goes
    on, DDS resends what it missed; it counts 0 lost and the bag holds every /clock step."""
    bag = tmp_path / 'rec'
    record = NodeProcess('bag_record', ['-o', str(bag), '--topics', *TOPICS],
                         tmp_path / 'record.log')
    sim = NodeProcess('sim_node', ['--ros-args', '-p', 'real_time_factor:=8', '-p',
                                   'duration:=12.0', '-p', 'wait_for_nodes:=[bag_record]'],
                      tmp_path / 'sim.log')
    try:
        _wait_for(sim, 'every sensor topic has its subscribers: starting', 60.0)
        time.sleep(0.2)
        os.kill(record.proc.pid, signal.SIGSTOP)
        time.sleep(1.0)  # 8 s of sim time at 8x: far more than a keep-last-10 history holds
        os.kill(record.proc.pid, signal.SIGCONT)
        assert sim.proc.wait(60) == 0, sim.output()  # it ends at 12 s of sim time
    finally:
        os.kill(record.proc.pid, signal.SIGCONT)
        sim.stop()
        code = record.stop()
    text = record.output()
    assert code == 0, text
    assert 'DDS reported 0 sample(s) lost' in text, text
    with open_bag(bag) as reader:
        clocks = sum(1 for _ in reader.messages(['/clock']))
    assert clocks == 1200, text  # every 10 ms step of the 12 s run
