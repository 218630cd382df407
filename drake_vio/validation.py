"""Small checks that turn bad configuration into one-line errors.

Every check raises ``ValueError`` with a message that names the field and
says what would fix it, so the command-line front end can print it as is.
"""

import contextlib

import numpy as np

MAX_REASON_CHARS = 500
"""A reason (or any error line) is cut to this many characters: a huge
value or a long message stays one readable line (docs/reliability.md)."""


def one_line(text, limit=MAX_REASON_CHARS):
    """The first line of ``text``, cut to ``limit`` characters (with an
    ellipsis and the length it had)."""
    text = str(text).strip()
    first = text.splitlines()[0] if text else ""
    if len(first) > limit:
        first = f"{first[:limit]}… ({len(first)} characters)"
    return first


class ScenarioError(ValueError):
    """A bad scenario (or sweep) field: one line that names the field as
    the user writes it, and the fix. Everything ``load_scenario`` and
    ``build_closed_loop`` reject is one of these."""


@contextlib.contextmanager
def scenario_errors():
    """Re-raises a ValueError from inside as a one-line ScenarioError."""
    try:
        yield
    except ScenarioError as e:
        raise ScenarioError(one_line(e)) from None
    except ValueError as e:
        raise ScenarioError(one_line(e)) from None


def require_finite(name, value):
    """Returns ``value`` as a float array, or raises if it is not numbers
    or any entry is not finite."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be numbers (got {value!r})") from None
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite numbers (got {value!r})")
    return array


def require_positive(name, value):
    """Returns ``value`` as a float, or raises unless it is finite and > 0."""
    number = float(require_finite(name, value))
    if not number > 0.0:
        raise ValueError(f"{name} must be a positive number (got {value!r})")
    return number


def require_nonnegative(name, value):
    """Returns ``value`` as a float array, or raises unless all entries are
    finite and >= 0."""
    array = require_finite(name, value)
    if np.any(array < 0.0):
        raise ValueError(f"{name} must not be negative (got {value!r})")
    return array


def require_shape(name, value, shape):
    """Returns ``value`` as a finite float array of the given shape."""
    array = require_finite(name, value)
    if array.shape != tuple(shape):
        raise ValueError(
            f"{name} must have shape {tuple(shape)} (got {array.shape})")
    return array
