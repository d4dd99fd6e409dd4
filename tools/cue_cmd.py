"""``cooptrack cue``: write a simulated run's mission cue (see :mod:`tools.briefing_cmd`)."""

from tools.briefing_cmd import add_cue_arguments as add_arguments
from tools.briefing_cmd import run_cue as run

__all__ = ["add_arguments", "run"]
