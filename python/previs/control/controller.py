"""Controllers: software components (a rule, a state machine, a neural net) that act on atoms.

A controller is plain Python — a callable ``fn(s)`` or an object with ``reset(s)`` and
``step(s)`` — attached to a :class:`~previs.Simulation` with the atoms it may act on, how often it
runs (every ``k`` rounds) and what it senses (a mapping of names to
:mod:`~previs.control.sensors`). Each time it runs it gets one :class:`Senses`: the round, the
read-only readings, and a zeroed impulse buffer ``s.impulse`` (K, 3) for its atoms. It returns
impulses — (3,) for all its atoms or (K, 3) — or writes them into ``s.impulse`` and returns None.
They are added to its atoms in that round only (``World.add_impulse``: velocity per round), so a
controller running every ``k`` rounds that means a steady push ``f`` per round returns ``k * f``
(the same momentum, given at once). Several controllers compose: their impulses add up.

The classes live in :mod:`previs.simulation`, below this package, because
:meth:`previs.Simulation.add_controller` makes them; they are named here for controllers' authors.
Not here: paths (:mod:`.drivers`), bonds made and broken while running (:mod:`.grasp`).
"""

from __future__ import annotations

from ..simulation import Controller, Senses

__all__ = ["Controller", "Senses"]
