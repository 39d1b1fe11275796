"""Shared helpers of the bike stack (see docs/architecture.md)."""
