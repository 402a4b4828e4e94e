"""Where an ESSG package's installed files are: ``share/<package>/...``, or its source tree."""
from __future__ import annotations

from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory


def share_dir(package: str, source_root: str | Path) -> Path:
    """``share/<package>`` of the installed package, else ``source_root`` (running from a source tree).

    ``source_root`` is the package's directory in the source tree (the one holding package.xml),
    which holds the same data directories (config/, models/, msg/) as the installed share.
    """
    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, ValueError, LookupError):
        return Path(source_root)


def package_root(module_file: str | Path) -> Path:
    """The source-tree package directory of a module file of it (``<pkg>/<pkg>/module.py`` -> ``<pkg>``)."""
    return Path(module_file).resolve().parents[1]
