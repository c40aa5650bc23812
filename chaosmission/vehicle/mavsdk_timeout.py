"""The one place that reaches into mavsdk's C library: the link timeout setter.

mavsdk 4.1's Python wrapper exposes no way to change MAVSDK's per-message timeout (0.5 s by
default), which a slow telemetry radio needs raised: every mission item waits for its request
within that time, five tries each. The C library underneath has ``mavsdk_set_timeout_s``; the
wrapper loads that library in ``mavsdk/cmavsdk_loader.py`` and keeps the MAVSDK instance's
handle on the synchronous object inside the asyncio one. Both are private, so everything that
depends on them lives here and fails with a clear message if a mavsdk release moves them.
"""

from __future__ import annotations

import ctypes
import math
from collections.abc import Callable

from mavsdk.asyncio import Mavsdk

from chaosmission.core.errors import ChaosmissionError


def _c_setter() -> Callable[[int, float], None]:
    """Find ``mavsdk_set_timeout_s(mavsdk_t, double)`` in the library mavsdk loaded."""
    try:
        from mavsdk.cmavsdk_loader import _cmavsdk_lib

        setter = _cmavsdk_lib.mavsdk_set_timeout_s
    except (ImportError, AttributeError) as exc:
        raise ChaosmissionError(
            "--timeout-s is not supported by the installed mavsdk (no mavsdk_set_timeout_s "
            "in its C library)"
        ) from exc
    setter.argtypes = [ctypes.c_void_p, ctypes.c_double]
    setter.restype = None
    return setter


def set_link_timeout(mavsdk: Mavsdk, timeout_s: float) -> None:
    """Set MAVSDK's per-message timeout (seconds) for transfers started after this call."""
    if not math.isfinite(timeout_s) or timeout_s <= 0:
        raise ChaosmissionError(f"--timeout-s must be a positive number, not {timeout_s}")
    handle = getattr(getattr(mavsdk, "_mavsdk", None), "_handle", None)
    if not handle:
        raise ChaosmissionError(
            "--timeout-s: cannot find the MAVSDK instance handle in the installed mavsdk"
        )
    _c_setter()(handle, float(timeout_s))
