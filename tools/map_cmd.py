"""``cooptrack map export``: write a scenario's city as GeoJSON (see :mod:`tools.briefing_cmd`)."""

from tools.briefing_cmd import add_map_arguments as add_arguments
from tools.briefing_cmd import run_map as run

__all__ = ["add_arguments", "run"]
