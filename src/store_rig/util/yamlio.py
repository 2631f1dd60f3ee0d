"""YAML parsing with libyaml's C parser when PyYAML was built with it, and two stricter rules.

``safe_load`` gives the documents of :func:`yaml.safe_load` (the same constructors; only the
scanner and parser are compiled, about ten times faster, which matters where bags are
opened: every channel carries its QoS profiles as YAML), except that

- a number in exponent form without a dot or without an exponent sign (``2e1``, ``1e-3``,
  ``1.0e12``) is a float, as YAML 1.2 reads it, where PyYAML's YAML 1.1 resolver left it a
  string;
- a key given twice in one mapping is an error naming the key and both lines, where PyYAML
  silently kept the last value.

:func:`error_line` turns a :class:`yaml.YAMLError` into one line (``line L, column C:
problem``) for a message to the user.
"""
from __future__ import annotations

import re
from typing import IO, Any

import yaml
from yaml.constructor import ConstructorError

_Base = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

#: YAML 1.2 core-schema floats with an exponent; those with a dot and a signed exponent
#: already resolve as floats in YAML 1.1, the rest (2e1, 1.0e12, .5E3) did not
_FLOAT_1_2 = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")


class SafeLoader(_Base):  # type: ignore[misc, valid-type]  # the C loader when built, else the Python one
    """The safe loader with the YAML 1.2 exponent floats and duplicate keys refused."""

    def construct_mapping(self, node: yaml.Node, deep: bool = False) -> dict:
        if isinstance(node, yaml.MappingNode):
            seen: dict = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                try:
                    first = seen.setdefault(key, key_node)
                except TypeError:       # an unhashable key: the base class says so
                    continue
                if first is not key_node:
                    raise ConstructorError(
                        "while constructing a mapping", node.start_mark,
                        f"duplicate key {key!r} (first on line {first.start_mark.line + 1})",
                        key_node.start_mark)
        return super().construct_mapping(node, deep=deep)


SafeLoader.yaml_implicit_resolvers = {k: list(v) for k, v in _Base.yaml_implicit_resolvers.items()}
SafeLoader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_1_2, list("-+0123456789."))


def safe_load(stream: str | bytes | IO) -> Any:
    """Parse one YAML document from a string or stream (raises :class:`yaml.YAMLError`)."""
    return yaml.load(stream, Loader=SafeLoader)


def error_line(exc: yaml.YAMLError) -> str:
    """One line for a YAML error: ``line L, column C: problem (context)``."""
    mark = getattr(exc, "problem_mark", None)
    problem = getattr(exc, "problem", None)
    if problem is None:
        return " ".join(str(exc).split())
    where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
    context = getattr(exc, "context", None)
    return f"{where}{problem}" + (f" ({context})" if context else "")
