"""Live head motion: a stream that turns audio blocks into head poses with a bounded delay (DESIGN §11).

:class:`HeadMotionStream` (:mod:`bayeshead.live.stream`) and the VMC/OSC
sender (:mod:`bayeshead.live.vmc`). The stream is imported on first use, so
that ``bayeshead --help`` does not load the decoder's compiled kernels.
"""
from __future__ import annotations

__all__ = ["HeadMotionStream", "Poses", "VMCSender"]


def __getattr__(name):
    if name in ("HeadMotionStream", "Poses"):
        from bayeshead.live import stream

        return getattr(stream, name)
    if name == "VMCSender":
        from bayeshead.live.vmc import VMCSender

        return VMCSender
    raise AttributeError(f"module 'bayeshead.live' has no attribute {name!r}")
