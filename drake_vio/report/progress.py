"""Progress of long simulations, on stderr."""

import sys

from pydrake.systems.framework import EventStatus


def progress_monitor(duration, every_s=5.0):
    """A simulator monitor that reports progress on stderr every
    ``every_s`` simulated seconds."""
    next_report = [every_s]

    def monitor(context):
        t = context.get_time()
        if t >= next_report[0]:
            print(f"  simulated {t:5.1f} / {duration:.1f} s",
                  file=sys.stderr)
            next_report[0] += every_s
        return EventStatus.Succeeded()
    return monitor
