"""Unit tests of the perception algorithms (no bus)."""
