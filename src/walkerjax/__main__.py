"""``python -m walkerjax``: the command line (see :mod:`walkerjax.cli`)."""

import sys

from walkerjax.cli import main

if __name__ == "__main__":
    sys.exit(main())
