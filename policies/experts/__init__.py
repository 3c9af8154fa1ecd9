"""Scripted experts (placeholder docstring)."""
