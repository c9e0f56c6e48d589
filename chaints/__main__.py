"""``python -m chaints``: the ``chaints`` command."""

import sys

from .cli import main

sys.exit(main())
