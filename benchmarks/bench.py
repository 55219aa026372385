"""Latency benchmark harness, as a plain script (same options as ``pcbf-rt bench``).

    python benchmarks/bench.py [--scenario NAME ...] [--method NAME ...] [--repeat N]
        [--quick] [--pin CPU] [--gc on|off] [--json PATH] [--markdown PATH] [--out DIR]
        [--all | --alloc --scaling --compile]

The harness lives in ``pcbf_rt.bench`` (importable from the installed package); see
docs/benchmarks.md for the options, the JSON schema and how to read the results.
"""

import sys

from pcbf_rt.bench import main

if __name__ == "__main__":
    sys.exit(main())
