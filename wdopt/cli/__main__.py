"""``python -m wdopt.cli``: the `wdopt` command."""

import sys

from wdopt.cli import main

sys.exit(main())
