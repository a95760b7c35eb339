"""Subcommands of ``nirsflow``."""
