"""``python -m signalsight.cli``: the ``signalsight`` command."""

import sys

from signalsight.cli import main

sys.exit(main())
