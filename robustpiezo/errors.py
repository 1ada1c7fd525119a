"""Typed outcomes and errors shared by all modules."""

from __future__ import annotations


class RobustPiezoError(Exception):
    """Base of every error robustpiezo raises on purpose (bad input, undefined result)."""
