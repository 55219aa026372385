"""``python -m pcbf_rt``: the same command line as the ``pcbf-rt`` script."""

import sys

from pcbf_rt.cli import main

if __name__ == "__main__":
    sys.exit(main())
