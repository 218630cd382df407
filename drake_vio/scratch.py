"""Per-context scratch space for a LeafSystem (docs/performance.md).

A system that keeps work between evaluations (its own plant context, the
last answer of a test that Drake asks twice on the same state) keeps it in
a dict that belongs to the *context*, not to the system: a cache entry
that nothing invalidates, the way Drake's own ``InverseDynamics`` owns a
plant context per context. One system object can then serve any number of
contexts (a sweep, a Monte-Carlo runner, two interleaved simulations).
"""

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import ValueProducer


def declare_scratch(system, description, make=dict):
    """Declares the scratch cache entry of ``system``; ``entry.Eval(
    context)`` returns that context's own object, made by ``make()`` when
    the context is."""
    return system.DeclareCacheEntry(
        description, ValueProducer(
            allocate=lambda: AbstractValue.Make(make()),
            calc=lambda context, value: None),
        prerequisites_of_calc={system.nothing_ticket()})
