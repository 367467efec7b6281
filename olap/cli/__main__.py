"""``python -m olap.cli``: the command line (``olap``)."""
import sys

from .app import main

sys.exit(main())
