"""``python -m cases.cli``: the ``forcestate`` command line."""

import sys

from cases.cli import main

if __name__ == "__main__":
    sys.exit(main())
