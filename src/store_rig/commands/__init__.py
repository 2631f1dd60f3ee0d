"""Subcommands of ``store-rig``; each module has ``add_parser(subparsers)``."""
