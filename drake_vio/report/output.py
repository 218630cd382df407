"""Writing a run's results all at once or not at all."""

import contextlib
import json
import math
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
