"""`csom bench core`'s stream timed in CPU time, for comparing two builds on a busy machine.

python bench/core_cpu.py [bench|drive] [OBSERVATIONS] [NODES]: the map of NODES nodes
(`build_map`), OBSERVATIONS of the bench stream (`make_stream`) or of 3 cm steps
(`make_drive_stream`), the first 2,000 a warm-up; prints the observations per CPU second of
the rest and which form of the hot paths ran (csom_mapper/core/speedups.py). CPU time rather
than wall clock: other processes on the cores slow the run less (caches and memory are still
shared, so alternate the builds and keep the best of a few runs).
"""

from __future__ import annotations

import sys
import time

from csom_mapper.benchmarks.core import BENCH_PARAMS, build_map, make_drive_stream, make_stream
from csom_mapper.core import speedups

WARM_UP = 2000


def main(argv: list[str]) -> None:
    """Build the map, run the stream, print the rate."""
    stream_of = argv[0] if argv else 'bench'
    count = int(argv[1]) if len(argv) > 1 else 20000
    size = int(argv[2]) if len(argv) > 2 else 10000
    som = build_map(size, BENCH_PARAMS)
    stream = (make_stream if stream_of == 'bench' else make_drive_stream)(count, 1)
    for obs in stream[:WARM_UP]:
        som.observe(obs)
    start = time.process_time()
    for obs in stream[WARM_UP:]:
        som.observe(obs)
    spent = time.process_time() - start
    print(f'{speedups.BACKEND} {stream_of}: {(count - WARM_UP) / spent:,.0f} obs/s CPU')


if __name__ == '__main__':
    main(sys.argv[1:])
