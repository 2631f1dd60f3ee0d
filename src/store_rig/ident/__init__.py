"""Identification of the unsteady aerodynamic coefficients from sensor data (issue 3).

- :mod:`.force_coefficients`: C_L, C_M and alpha from the measured response (seed 000 Eqs. 5-6).
- :mod:`.conditioning`: matched filtering, difference stencils, RVDT/accelerometer fusion.
- :mod:`.lsp`: seed 000's least-squares procedure (Eqs. 11-18), per gust cycle.
- :mod:`.output_error`: Eqs. (7)-(9) integrated in time and fitted to C_z.
- :mod:`.excitation`: insufficient excitation and missing-data checks, with reasons.
- :mod:`.freqresp`: C(k) from a stepped-frequency gust sweep (seed 001), Theodorsen's C(k).
- :mod:`.streaming`: :class:`OnlineIdentifier`, the object the node and ``analyze`` share.
"""
from .streaming import (
    METHOD_LSP,
    METHOD_OE,
    METHODS,
    CycleReport,
    IdentOptions,
    MethodResult,
    OnlineIdentifier,
    SegmentSummary,
)

__all__ = ["METHOD_LSP", "METHOD_OE", "METHODS", "CycleReport", "IdentOptions", "MethodResult",
           "OnlineIdentifier", "SegmentSummary"]
