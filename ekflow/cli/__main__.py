"""``python -m ekflow.cli``: the ``ekflow`` command."""

import sys

from ekflow.cli import main

sys.exit(main())
