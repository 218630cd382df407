"""Two runs' logs compared array by array (not a test: the check behind
docs/performance.md, "Issue 31")::

    python3 tests/compare_logs.py A/log.npz B/log.npz [--tolerance 1e-9]

For each array of both files: bit for bit, or the largest difference
relative to the array's largest magnitude, max |a − b| / max |a| (NaNs
must sit at the same places). Exits 1 when any array is beyond the
tolerance, or differs in shape, kind or NaN pattern.
"""

import argparse
import sys

import numpy as np


def compare(a_path, b_path, tolerance):
    """(the worst relative difference, lines to print, failures)."""
    a, b = np.load(a_path), np.load(b_path)
    lines, failures, worst = [], 0, 0.0
    for key in sorted(set(a.files) | set(b.files)):
        if key not in a.files or key not in b.files:
            lines.append(f"{key}: only in {'A' if key in a.files else 'B'}")
            continue
        x, y = a[key], b[key]
        if x.shape != y.shape or x.dtype.kind != y.dtype.kind:
            lines.append(f"{key}: {x.shape} {x.dtype} vs {y.shape} "
                         f"{y.dtype}")
            failures += 1
            continue
        if x.dtype.kind not in "fc":
            if not np.array_equal(x, y):
                lines.append(f"{key}: differs")
                failures += 1
            continue
        if np.array_equal(x, y, equal_nan=True):
            continue
        if not np.array_equal(np.isnan(x), np.isnan(y)):
            lines.append(f"{key}: NaNs at other places")
            failures += 1
            continue
        finite = np.isfinite(x)
        scale = np.max(np.abs(x[finite]), initial=0.0)
        diff = np.max(np.abs(x[finite] - y[finite]), initial=0.0)
        relative = diff / scale if scale > 0 else float(diff > 0) * np.inf
        worst = max(worst, relative)
        lines.append(f"{key}: max abs diff {diff:.3e}, relative "
                     f"{relative:.3e}")
        if not relative <= tolerance:
            failures += 1
    return worst, lines, failures


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("a")
    parser.add_argument("b")
    parser.add_argument("--tolerance", type=float, default=1e-9)
    args = parser.parse_args(argv)
    worst, lines, failures = compare(args.a, args.b, args.tolerance)
    print("\n".join(lines))
    print(f"worst relative difference {worst:.3e}; "
          f"{failures} arrays beyond {args.tolerance:g}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
