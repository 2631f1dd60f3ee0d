"""YAML parsing with libyaml's C parser when PyYAML was built with it.

``safe_load`` gives the same documents as :func:`yaml.safe_load` (the same resolvers and
constructors; only the scanner and parser are compiled) about ten times faster, which
matters where bags are opened: every channel carries its QoS profiles as YAML.
"""
from __future__ import annotations

import yaml

SafeLoader = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def safe_load(stream):
    """Parse one YAML document from a string or stream (raises :class:`yaml.YAMLError`)."""
    return yaml.load(stream, Loader=SafeLoader)
