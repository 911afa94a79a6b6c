"""Cloud messages read straight from their bytes into numpy (placeholder: filled by issue 21 item 2)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

#: normalised message type -> decoder(raw bytes, is_ros1) returning a message-like object
FAST_DECODERS: dict[str, Callable[[bytes, bool], Any]] = {}
