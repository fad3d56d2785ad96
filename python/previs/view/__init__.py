"""Seeing a model: the live browser view, trajectory playback and HTML export (viser).

Needs the ``view`` extra (``pip install previs[view]``). :class:`LiveView` runs a simulation and
shows it; :class:`TrajectoryView` plays recorded frames; :func:`export_html` writes one
self-contained HTML file that plays offline.
"""

from .app import SPHERE_LIMIT, LiveView, TrajectoryView
from .runner import Runner, Snapshot

__all__ = ["SPHERE_LIMIT", "LiveView", "TrajectoryView", "Runner", "Snapshot"]
