"""Layouts of the result messages over time: AeroCoefficients and LcoStatus gained a ``cycle``
field (before it, the nodes wrote the counter into ``header.frame_id`` as "cycle N").  A bag
tells which layout it holds by the message definition stored with it (its schema)."""
from __future__ import annotations

import re

#: types that gained the ``cycle`` field
CYCLE_TYPES = ("store_rig_msgs/msg/AeroCoefficients", "store_rig_msgs/msg/LcoStatus")
_CYCLE_LINE = re.compile(r"^\s*u?int32\s+cycle\b", re.MULTILINE)


def legacy_layout(schema_text: str) -> bool:
    """Whether a stored definition of a :data:`CYCLE_TYPES` message predates the ``cycle``
    field (only the top-level definition counts, not the nested types after the ``===`` line)."""
    return _CYCLE_LINE.search(schema_text.split("=" * 80, 1)[0]) is None
