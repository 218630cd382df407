"""Writing a run's results all at once or not at all."""

import contextlib
import json
import math
import os
import shutil
import tempfile
from pathlib import Path


def check_output_dir(out, name="--out", run=True):
    """Returns ``out`` as a Path, or raises ValueError if it is empty, the
    root, the working directory itself, a symlink, a file, or its parent
    folder does not exist (a results folder is replaced whole); with
    ``run`` (a run's folder, not a sweep's) also unless it is the run's own
    (``check_own_folder``)."""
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
    if run:
        check_own_folder(out, name)
    return out


LOCK_NAME = ".drake-vio.lock"
# What a sweep's or a comparison's folder holds (never a run's).
_NOT_A_RUN = ("rows", "cells", "runs.csv", "summary.json", "table.csv",
              LOCK_NAME)


def check_own_folder(out, name="--out"):
    """Raises ValueError unless ``out`` is missing, empty or a run's own
    results (it holds metrics.json and nothing of a sweep or a comparison,
    nor a lock): a run replaces its folder whole, and must not delete a
    sweep's rows or a folder someone else wrote (docs/reliability.md)."""
    out = Path(out)
    if not out.is_dir():
        return
    try:
        entries = {p.name for p in out.iterdir()}
    except OSError as e:
        raise ValueError(f"{name}: cannot read {out} ({e.strerror})") from None
    if not entries:
        return
    held = sorted(entries.intersection(_NOT_A_RUN))
    if held:
        what = ("is in use or kept by a drake-vio sweep or comparison"
                if LOCK_NAME in held else
                "holds a drake-vio sweep or comparison")
        raise ValueError(f"{name}: {out} {what} ({', '.join(held)}); a run "
                         f"replaces its folder whole: choose another one")
    if "metrics.json" not in entries:
        raise ValueError(f"{name}: {out} holds files that no drake-vio run "
                         f"wrote (no metrics.json); a run replaces its "
                         f"folder whole: choose an empty or new folder")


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
    try:  # a sweep may have taken the folder meanwhile
        check_own_folder(out, name)
    except ValueError:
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
def json_ready(tree, prefix=""):
    """(``tree`` with every NaN or infinite float replaced by None, the
    dotted names of those replaced): strict JSON has no NaN or Infinity
    (docs/reliability.md, "JSON"). Numpy scalars become Python numbers."""
    names = []

    def clean(value, name):
        if isinstance(value, dict):
            return {k: clean(v, f"{name}{k}.") for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [clean(v, f"{name}{i}.") for i, v in enumerate(value)]
        if hasattr(value, "item") and not isinstance(value, (str, bytes)):
            value = value.item()  # a numpy scalar
        if isinstance(value, float) and not math.isfinite(value):
            names.append(name.rstrip("."))
            return None
        return value
    return clean(tree, prefix), names


def strict_dumps(tree, **kwargs):
    """``json.dumps`` of ``tree`` made ``json_ready`` (raises on anything
    that is still not strict JSON)."""
    return json.dumps(json_ready(tree)[0], allow_nan=False, **kwargs)


def with_null_reasons(metrics):
    """``metrics`` made ``json_ready``, with ``non_finite`` (when any) the
    dotted names of the values that were NaN or infinite and are null."""
    clean, names = json_ready(metrics)
    if names:
        clean["non_finite"] = names
        clean.setdefault("warnings", []).append(
            f"{len(names)} value(s) were NaN or infinite and are null: "
            f"{', '.join(names[:5])}{' …' if len(names) > 5 else ''}")
    return clean


def write_atomic(path, text):
    """``path`` replaced whole by ``text``: written beside it, then renamed
    over it, so no partial file is left, even when interrupted (a rename
    replaces a symbolic link, never its target)."""
    path = Path(path)
    temporary = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        temporary.write_text(text, encoding="utf-8")
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(OSError):
            temporary.unlink()
        raise
