"""Seeing a model: the live browser view, trajectory playback and HTML export (viser).

Needs the ``view`` extra (``pip install previs[view]``). :class:`LiveView` runs a simulation and
shows it; :class:`TrajectoryView` plays recorded frames; :func:`export_html` writes one
self-contained HTML file that plays offline. ``colours`` and ``camera`` import without viser.
"""

from __future__ import annotations

from typing import Any

__all__ = ["SPHERE_LIMIT", "LiveView", "TrajectoryView", "Runner", "Snapshot", "export_html"]

_WHERE = {
    "SPHERE_LIMIT": "app",
    "LiveView": "app",
    "TrajectoryView": "app",
    "Runner": "runner",
    "Snapshot": "runner",
    "export_html": "export",
}


def __getattr__(name: str) -> Any:  # viser is imported only when a view is asked for
    if name in _WHERE:
        import importlib

        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
