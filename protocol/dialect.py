"""Access to the generated cooptrack dialect, and registration with stock pymavlink tools.

The generated module (``protocol/_generated/cooptrack.py``, see :mod:`protocol.generate`) is a
complete pymavlink dialect: ardupilotmega plus the cooptrack messages. Importing this module has
no side effects; the functions below do the work when called:

- :func:`mavlink_module` returns the generated module (for ``MAVLink_*_message`` classes, enums
  and ``mavlink_map``). Our own :class:`protocol.codec.Codec` only needs this.
- :func:`register_with_pymavlink` makes stock ``pymavlink.mavutil.mavlink_connection(...)``
  (UDP links and tlog readers in this process) decode cooptrack messages. It sets
  ``MAVLINK20=1`` *before* importing ``pymavlink.mavutil``: without it the first MAVLink 2
  packet makes mavutil rebuild ``conn.mav`` from the v10 dialect, silently dropping the custom
  dialect and any signing state. Register before opening a tlog: its reader indexes messages
  with the dialect that is global at open time.
- :func:`install_for_pymavlink_tools` copies the module and XMLs into pymavlink's installed
  ``dialects/v20`` directory so other processes (``mavlogdump.py --dialect cooptrack``,
  MAVProxy ``--dialect cooptrack``) can load it by name.
"""

from __future__ import annotations

import importlib
import logging
import os
import shutil
import sys
from pathlib import Path
from types import ModuleType

logger = logging.getLogger(__name__)

DIALECT_NAME = "cooptrack"
_GENERATED_MODULE = "protocol._generated.cooptrack"
_PYMAVLINK_MODULE = "pymavlink.dialects.v20.cooptrack"
PROTOCOL_DIR = Path(__file__).resolve().parent


def mavlink_module() -> ModuleType:
    """Return the generated pymavlink module for the cooptrack dialect (MAVLink 2)."""
    module = sys.modules.get(_GENERATED_MODULE)  # called per message: skip importlib when loaded
    return module if module is not None else importlib.import_module(_GENERATED_MODULE)


def dialect_xml_files() -> list[Path]:
    """The dialect XML and every vendored XML it includes, cooptrack.xml first."""
    main = PROTOCOL_DIR / "cooptrack.xml"
    return [main] + sorted(p for p in PROTOCOL_DIR.glob("*.xml") if p != main)


def register_with_pymavlink() -> ModuleType:
    """Make stock ``pymavlink.mavutil`` in this process use the cooptrack dialect.

    Puts the generated module into ``sys.modules`` as ``pymavlink.dialects.v20.cooptrack``
    (and as an attribute of that package, which ``mavutil.set_dialect`` needs), sets
    ``MAVLINK20=1`` before mavutil is imported and calls ``mavutil.set_dialect('cooptrack')``.
    Idempotent. Connections opened *before* the call keep their old dialect. Returns
    ``pymavlink.mavutil`` for convenience.
    """
    if "pymavlink.mavutil" in sys.modules and "MAVLINK20" not in os.environ:
        logger.warning(
            "pymavlink.mavutil was imported before MAVLINK20 was set; connections opened "
            "earlier may fall back to MAVLink 1 and drop the cooptrack dialect"
        )
    os.environ["MAVLINK20"] = "1"
    module = mavlink_module()
    import pymavlink.dialects.v20 as v20_package

    sys.modules[_PYMAVLINK_MODULE] = module
    setattr(v20_package, DIALECT_NAME, module)

    from pymavlink import mavutil

    if mavutil.mavlink is not module:
        mavutil.set_dialect(DIALECT_NAME)
        logger.info("pymavlink.mavutil now uses the %s dialect", DIALECT_NAME)
    return mavutil


def pymavlink_dialects_dir() -> Path:
    """The installed ``pymavlink/dialects/v20`` directory (where ``--dialect NAME`` looks)."""
    import pymavlink.dialects.v20 as v20_package

    return Path(v20_package.__file__).resolve().parent


def install_for_pymavlink_tools(target_dir: Path | None = None) -> Path:
    """Copy the generated module and the XMLs into pymavlink's dialect directory.

    After this, any process can decode cooptrack with ``--dialect cooptrack`` (mavlogdump,
    MAVProxy). ``cooptrack.py`` and ``cooptrack.xml`` are always (over)written; the vendored
    include XMLs are copied only where missing, so pymavlink's own files are never replaced.
    ``target_dir`` defaults to :func:`pymavlink_dialects_dir` (tests pass a temporary copy).
    Returns the path of the installed ``cooptrack.py``. Raises ``OSError`` (e.g. permission
    denied) if the directory is not writable.
    """
    target = Path(target_dir) if target_dir is not None else pymavlink_dialects_dir()
    target.mkdir(parents=True, exist_ok=True)
    source_py = Path(mavlink_module().__file__)
    installed_py = target / f"{DIALECT_NAME}.py"
    shutil.copyfile(source_py, installed_py)
    for xml in dialect_xml_files():
        dest = target / xml.name
        if xml.name == f"{DIALECT_NAME}.xml" or not dest.exists():
            shutil.copyfile(xml, dest)
    logger.info("installed the %s dialect into %s", DIALECT_NAME, target)
    return installed_py
