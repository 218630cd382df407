"""The scenario's ``loop`` section: how the closed loop is composed.

The blocks' own sections (``observer``, ``controller``, ...) carry their
parameters; this section carries the choices of *which* block sits in the
loop, so that ``diagram.py``, its only reader, decides the composition in
one place (docs/performance.md, "Sampled forms"). It starts with the forms
of the two hybrid blocks:

* ``observer_form``: ``continuous`` = the HybridObserver, which integrates
  the flow of docs/math.md §2.3 and jumps through a witness function (the
  default; the paper's form); ``sampled`` = the same observer as one
  discrete update at the IMU's rate, the exact step of docs/math.md §2.5
  (``observer.sampled.SampledHybridObserver``; needs a sampled IMU). The
  invariant EKF (``observer.kind: invariant_ekf``) is a discrete filter at
  the IMU's rate already and is the same block under either form.
* ``controller_form``: ``continuous`` = the HybridTaskSpaceController,
  whose θ is a continuous state and whose jumps fire through a witness
  function, sampled by a zero-order hold at ``controller.rate_hz`` (the
  default); ``sampled`` = the same law as one discrete update at
  ``controller.rate_hz``: jump test, θ step and torque, no witness (needs
  ``controller.rate_hz`` > 0).
"""

from dataclasses import dataclass

FORMS = ("continuous", "sampled")


@dataclass
class LoopConfig:
    """The loop's composition (module docstring)."""

    observer_form: str = "continuous"
    controller_form: str = "continuous"

    def validate(self, prefix="loop"):
        """Raises ValueError naming the first bad field; returns ``self``."""
        for name in ("observer_form", "controller_form"):
            value = getattr(self, name)
            if value not in FORMS:
                raise ValueError(f"{prefix}.{name} must be one of "
                                 f"{', '.join(FORMS)} (got {value!r})")
        return self

    @property
    def sampled_observer(self):
        return self.observer_form == "sampled"

    @property
    def sampled_controller(self):
        return self.controller_form == "sampled"
