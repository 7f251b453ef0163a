"""Parts from other installed packages, found through entry points."""

from __future__ import annotations

from functools import cache
from importlib import metadata


@cache
def discover(group: str) -> dict[str, object]:
    """The objects registered under entry-point ``group``, by entry-point name."""
    out: dict[str, object] = {}
    for ep in metadata.entry_points(group=group):
        try:
            out[ep.name] = ep.load()
        except Exception as e:  # a broken plug-in is named, not a traceback
            raise ValueError(
                f"plug-in {ep.value!r} ({group} {ep.name!r}) failed to load: {e}"
            ) from None
    return out
