"""Reading a mission's JSON files (the cue, the map) with one clear error for a file that cannot be."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def read_json(path: str | Path, error: type[ValueError], what: str) -> Any:
    """The JSON document of ``path``; ``error`` (a ValueError subclass) naming the file when it
    cannot be read, is not UTF-8 or is not JSON."""
    file = Path(path)
    try:
        return json.loads(file.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise error(f"{file}: cannot read {what}: {exc}") from None
