"""ParameterDescriptor of a typed parameter (type, read-only, optional range), for the nodes
that declare their parameters from a table (the recorder and the player)."""
from __future__ import annotations

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor


def typed_descriptor(text: str, ptype: int, *, fmin: float | None = None, fmax: float | None = None,
                     imin: int | None = None, imax: int | None = None, read_only: bool = True) -> ParameterDescriptor:
    """``text`` and the ``ParameterType`` ``ptype``; a float range [fmin, fmax] or an integer
    range [imin, imax] (both ends given)."""
    d = ParameterDescriptor(description=text, type=ptype, read_only=read_only)
    if fmin is not None:
        assert fmax is not None     # a range is given as both ends
        d.floating_point_range = [FloatingPointRange(from_value=float(fmin), to_value=float(fmax), step=0.0)]
    if imin is not None:
        assert imax is not None
        d.integer_range = [IntegerRange(from_value=int(imin), to_value=int(imax), step=0)]
    return d
