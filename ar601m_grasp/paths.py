"""Where the package's share files (urdf/, config/) are, installed or in a source checkout."""

import sys
from pathlib import Path

PACKAGE = 'ar601m_grasp'
_SOURCE_ROOT = Path(__file__).resolve().parent.parent


def share_dir() -> Path:
    """The package's share directory.

    Code and data come from the same place: when this module was imported from a source
    checkout, its urdf/ and config/ are used; an installed package looks itself up through
    the ament index (a ROS workspace, or the venv with AMENT_PREFIX_PATH set), then in this
    interpreter's prefix (a venv without the variable).
    """
    if (_SOURCE_ROOT / 'package.xml').is_file() and (_SOURCE_ROOT / 'urdf').is_dir():
        return _SOURCE_ROOT
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE))
    except (ImportError, LookupError, OSError, ValueError):
        pass
    return Path(sys.prefix) / 'share' / PACKAGE


def urdf_path(name: str = 'ar601m_right_arm.urdf') -> Path:
    """Path of a URDF file shipped with the package (``urdf/<name>``)."""
    return share_dir() / 'urdf' / name


def config_path(name: str) -> Path:
    """Path of a parameter file shipped with the package (``config/<name>``)."""
    return share_dir() / 'config' / name
