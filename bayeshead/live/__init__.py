"""Live head motion: a stream that turns audio blocks into head poses with a bounded delay (DESIGN §11).

:class:`HeadMotionStream` (:mod:`bayeshead.live.stream`) and the VMC/OSC
sender (:mod:`bayeshead.live.vmc`); :mod:`bayeshead.live.compensation` scales
the stream's cautious causal base pose to the offline amplitude. The stream is imported on first use, so
that ``bayeshead --help`` does not load the decoder's compiled kernels.
"""
from __future__ import annotations

__all__ = ["HeadMotionStream", "Poses", "StreamCompensation", "VMCSender", "fit_compensation", "load_compensation"]


def __getattr__(name):
    if name in ("HeadMotionStream", "Poses"):
        from bayeshead.live import stream

        return getattr(stream, name)
    if name in ("StreamCompensation", "fit_compensation", "load_compensation"):
        from bayeshead.live import compensation

        return getattr(compensation, name)
    if name == "VMCSender":
        from bayeshead.live.vmc import VMCSender

        return VMCSender
    raise AttributeError(f"module 'bayeshead.live' has no attribute {name!r}")
