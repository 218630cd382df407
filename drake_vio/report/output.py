"""Writing a run's results all at once or not at all."""

import contextlib
import os
import shutil
import tempfile
from pathlib import Path


def check_output_dir(out, name="--out"):
    """Returns ``out`` as a Path, or raises ValueError if it is empty, the
    root, the working directory itself, a symlink, a file, or its parent
    folder does not exist (a results folder is replaced whole)."""
    if str(out).strip() == "":
        raise ValueError(f"{name}: give a folder name (got an empty one)")
    out = Path(out)
    if out.is_symlink():
        raise ValueError(f"{name}: {out} is a symbolic link; name the "
                         f"folder itself")
    resolved = out.resolve()
    if resolved == Path(resolved.anchor):
        raise ValueError(f"{name}: {out} is the root folder; choose a "
                         f"folder of its own")
    if resolved == Path.cwd().resolve():
        raise ValueError(f"{name}: {out} is the working directory itself; "
                         f"choose a folder inside it")
    parent = resolved.parent
    if not parent.is_dir():
        raise ValueError(
            f"{name}: the parent folder {parent} does not exist; create it "
            f"or choose another output folder")
    if out.exists() and not out.is_dir():
        raise ValueError(f"{name}: {out} is a file, not a folder")
    return out


@contextlib.contextmanager
def staged_output_dir(out, name="--out"):
    """Yields a scratch folder beside ``out``; on success it replaces
    ``out`` whole (an older run's files do not survive), on failure it is
    removed, so a failed run leaves nothing half-written behind."""
    out = check_output_dir(out, name)
    parent = out.resolve().parent
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-",
                                  dir=parent))
    umask = os.umask(0)
    os.umask(umask)
    stage.chmod(0o777 & ~umask)  # mkdtemp makes it private
    try:
        yield stage
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    if not out.exists():
        try:
            os.replace(stage, out)
        except OSError as e:
            shutil.rmtree(stage, ignore_errors=True)
            raise OSError(f"{name}: could not move the results into {out} "
                          f"({e.strerror}); nothing was written") from None
        return
    # Two renames in one folder: the old run is moved aside, the new one
    # moved in, and only then is the old one deleted.
    old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=parent))
    try:
        os.replace(out, old / "run")
        try:
            os.replace(stage, out)
        except OSError:
            os.replace(old / "run", out)  # put the old run back
            raise
    except OSError as e:
        shutil.rmtree(stage, ignore_errors=True)
        shutil.rmtree(old, ignore_errors=True)
        raise OSError(f"{name}: could not move the results into {out} "
                      f"({e.strerror}); nothing was written") from None
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        shutil.rmtree(old, ignore_errors=True)
        raise
    shutil.rmtree(old, ignore_errors=True)


def write_files(folder, files, stale=()):
    """Writes ``files`` ({name: bytes}) into ``folder`` all at once or not
    at all: each goes to a temporary file beside its place first (never
    through a symlink), and only when every one is written and synced are
    they renamed into place, in order (a rename needs no space, so a full
    disk leaves the folder as it was). Names in ``stale`` that ``files``
    lacks are then removed (an older run's figure).

    Raises:
        OSError: one line naming the file that could not be written.
    """
    folder = Path(folder)
    staged = []
    try:
        for name, data in files.items():
            fd, temporary = tempfile.mkstemp(prefix=f".{name}.", dir=folder,
                                             suffix=".partial")
            staged.append((Path(temporary), folder / name))
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
    except OSError as e:
        for temporary, _ in staged:
            with contextlib.suppress(OSError):
                temporary.unlink()
        raise OSError(f"could not write {folder / name} ({e.strerror}); "
                      f"the folder keeps the files it had") from None
    except BaseException:
        for temporary, _ in staged:
            with contextlib.suppress(OSError):
                temporary.unlink()
        raise
    umask = os.umask(0)
    os.umask(umask)
    for temporary, target in staged:
        temporary.chmod(0o666 & ~umask)  # mkstemp makes it private
        os.replace(temporary, target)  # replaces a symlink, not its target
    for name in stale:
        if name not in files:
            with contextlib.suppress(FileNotFoundError):
                (folder / name).unlink()
