"""``python -m signalsight``: the ``signalsight`` command."""

import sys

from signalsight.cli import main

if __name__ == "__main__":  # not again in a spawned child (the control process)
    sys.exit(main())
