"""``python -m pcbf_rt.bench``: the benchmark harness."""

import sys

from pcbf_rt.bench.cli import main

sys.exit(main())
