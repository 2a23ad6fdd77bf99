"""``python -m pidlab`` is the ``pidlab`` command."""

import sys

from pidlab.cli import main

sys.exit(main())
