"""Planners (being written)."""
