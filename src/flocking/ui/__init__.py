"""A page to watch and command a flight and to replay any run (issue 22).

``flocking view RUN_DIR...`` serves recorded runs (flocking runs, formation runs, flights);
``flocking gcs MISSION --ui`` serves the live flight. The server is aiohttp (the ``ui`` extra);
the page is plain ES modules and a canvas, shipped with the package (no build step, nothing
fetched at run time).
"""

from __future__ import annotations

__all__ = ["RunSource", "UiServer", "LiveFeed"]


def __getattr__(name: str):
    if name == "RunSource":
        from flocking.ui.runs import RunSource

        return RunSource
    if name == "UiServer":
        from flocking.ui.server import UiServer

        return UiServer
    if name == "LiveFeed":
        from flocking.ui.live import LiveFeed

        return LiveFeed
    raise AttributeError(f"module 'flocking.ui' has no attribute {name!r}")
