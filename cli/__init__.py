"""Thin command-line layer over ``sim`` and ``nirsflow``."""
