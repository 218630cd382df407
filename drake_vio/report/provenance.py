"""What produced a results folder: versions, commit, platform, command."""

import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path


def _version(distribution):
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def _git(*args):
    """git's answer in the package's folder, or None (no git, not a
    checkout, an installed copy)."""
    try:
        out = subprocess.run(
            ["git", "-C", str(Path(__file__).resolve().parents[2]), *args],
            capture_output=True, text=True, timeout=5, check=True)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip()


def provenance(argv=None):
    """provenance.json's content."""
    commit = _git("rev-parse", "HEAD")
    status = _git("status", "--porcelain") if commit else None
    import numpy
    return {
        "drake_vio_version": _version("drake-vio"),
        "git_commit": commit,
        "git_dirty": None if status is None else bool(status),
        "python": sys.version.split()[0],
        "drake": _version("drake"),
        "numpy": numpy.__version__,
        "platform": platform.platform(),
        "command_line": list(sys.argv if argv is None else argv),
    }
