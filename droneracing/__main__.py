"""``python -m droneracing``: the ``droneracing`` command."""

import sys

from droneracing.interfaces.cli import main

sys.exit(main())
