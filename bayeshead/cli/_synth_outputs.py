"""synth's output options: ``--format``, ``--bvh-template``/``--joint``, ``--gain``/``--gains``.

Kept out of ``commands.py`` (one concept per module). Only the standard
library at import time: the CLI starts fast; numpy and the writers are
imported inside the functions.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

FORMAT_CHOICES = ("csv", "bvh", "glb")
DEFAULT_FORMATS = ("csv", "bvh")


def formats(text: str) -> tuple[str, ...]:
    """argparse type of ``--format``: a comma-separated list of csv, bvh, glb (or ``all``)."""
    parts = [p.strip().lower() for p in text.split(",")]
    if parts == ["all"]:
        return FORMAT_CHOICES
    bad = [p for p in parts if p not in FORMAT_CHOICES]
    if bad or not text.strip():
        raise argparse.ArgumentTypeError(
            f"expected a comma-separated list of {', '.join(FORMAT_CHOICES)} (or all), got {text!r}"
        )
    return tuple(f for f in FORMAT_CHOICES if f in parts)


def _gain(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"expected a finite gain >= 0, got {text!r}")
    return value


def gain(text: str) -> float:
    """argparse type of ``--gain``: one finite gain >= 0 for the three angles."""
    return _gain(text)


def gains(text: str) -> tuple[float, float, float]:
    """argparse type of ``--gains``: three finite gains >= 0, ``PITCH,YAW,ROLL``."""
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected three gains PITCH,YAW,ROLL, got {text!r}")
    return tuple(_gain(p.strip()) for p in parts)


def add_arguments(p) -> None:
    """The output and amplitude options of the synth parser."""
    add_output_arguments(p)
    add_gain_arguments(p)


def add_output_arguments(p) -> None:
    """--format, --bvh-template, --joint, --bvh-axes."""
    p.add_argument(
        "--format", type=formats, default=DEFAULT_FORMATS, metavar="LIST",
        help="take files to write: a comma-separated list of csv, bvh, glb, or all (default csv,bvh); "
        "glb is glTF 2.0 binary, an animated node Head that Blender and three.js import",
    )
    p.add_argument(
        "--bvh-template", type=Path, default=None, metavar="FILE.bvh",
        help="write each take_<i>.bvh into a copy of this skeleton: the rotation of --joint is replaced by the take, "
        "composed with the joint's pose in the file's first frame, at the file's frame time; every other channel kept",
    )
    p.add_argument("--joint", default=None, help="joint of --bvh-template that carries the head (default Head)")
    p.add_argument(
        "--bvh-axes", choices=("world", "joint"), default="world",
        help="axes of the take in --bvh-template: world (the file's axes, x left, y up, z forward; default) "
        "or joint (the joint's own axes at rest)",
    )


def add_gain_arguments(p) -> None:
    """--gain G | --gains P,Y,R (mutually exclusive; bad values are usage errors, exit 2)."""
    amp = p.add_mutually_exclusive_group()
    amp.add_argument(
        "--gain", type=gain, default=None, metavar="G",
        help="scale the motion about the sentence mean by G (0: a still head at the mean, 2: twice the motion); "
        "multiplies the calibrated gains",
    )
    amp.add_argument(
        "--gains", type=gains, default=None, metavar="P,Y,R",
        help="the same with one gain per angle (pitch, yaw, roll)",
    )


def user_gains(args):
    """The gains asked for on the command line as an array (3,), or None (no --gain/--gains)."""
    import numpy as np

    if args.gain is not None:
        return np.full(3, args.gain)
    if args.gains is not None:
        return np.asarray(args.gains, dtype=float)
    return None


def apply_user_gains(takes, user):
    """``takes`` with the motion scaled about each take's sentence mean by ``user`` (3,).

    Composes with the gains the takes were drawn with (a calibration's):
    ``m + u (m + g (X - m) - m) = m + u g (X - m)``, and the scaled takes'
    mean is still ``m``, so the result is the product ``u * g`` applied to
    the uncalibrated motion; ``takes.gains`` records that product.
    """
    import dataclasses

    from bayeshead.synthesis.trajectory import apply_amplitude

    if user is None:
        return takes
    return dataclasses.replace(takes, angles=apply_amplitude(takes.angles, user), gains=takes.gains * user)


def prepare(args):
    """Check the output options before any work; returns the loaded --bvh-template or None."""
    from bayeshead._errors import BayesheadError, InputError

    if "glb" in args.format:
        try:
            import pygltflib  # noqa: F401
        except ImportError:
            raise BayesheadError("--format glb needs the package pygltflib (pip install pygltflib)") from None
    if args.bvh_template is None:
        if args.joint is not None:
            raise InputError("--joint needs --bvh-template")
        if args.bvh_axes != "world":
            raise InputError("--bvh-axes needs --bvh-template")
        return None
    if "bvh" not in args.format:
        raise InputError(f"--bvh-template writes take_<i>.bvh, but --format {','.join(args.format)} has no bvh")
    from bayeshead.synthesis.bvh_template import load_bvh_template

    return load_bvh_template(args.bvh_template, joint=args.joint or "Head")


def write_options(args, template) -> dict:
    """Keyword arguments of :func:`~bayeshead.synthesis.export.write_takes` from the options."""
    return {"formats": args.format, "bvh_template": template, "bvh_axes": args.bvh_axes}


def describe(args) -> str:
    """The take files' extensions for the 'wrote ...' message, e.g. ``.csv, .bvh into skeleton.bvh``."""
    ext = ", ".join(f".{f}" for f in args.format)
    return ext + (f"; .bvh into a copy of {args.bvh_template}" if args.bvh_template is not None else "")
