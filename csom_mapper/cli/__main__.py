"""`python -m csom_mapper.cli ...`, the same as `csom ...`."""

import sys

from csom_mapper.cli import main

sys.exit(main())
