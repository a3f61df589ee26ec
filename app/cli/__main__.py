"""``python -m app.cli``: the ``facet`` command."""

import sys

from app.cli.main import main

sys.exit(main())
