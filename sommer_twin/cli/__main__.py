"""``python -m sommer_twin.cli``: the same as the ``sommer-twin`` console script."""
from . import run

run()
