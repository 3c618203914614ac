"""`csom params`: print mapper_node's parameter file, generated from the spec.

    csom params > config/mapper.yaml

Every parameter (the CSOM's, csom_mapper.core.params, and the session and node settings,
csom_mapper.pipeline.settings) with its default, its help and its range or choices as a
comment. config/mapper.yaml is this text; test/test_settings.py checks it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from csom_mapper.pipeline.settings import parameters_yaml


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `csom params`."""
    parser.add_argument('--out', type=Path, default=None,
                        help='write the file here (default: print it)')


def run(args: argparse.Namespace) -> int:
    """Print (or write) the parameter file."""
    text = parameters_yaml()
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.write_text(text, encoding='utf-8')
    return 0
