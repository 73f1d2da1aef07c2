"""``python -m sommer_twin.cli``: the same as the ``sommer-twin`` console script."""
import sys

from . import main

sys.exit(main())
