"""MCAP recording, replay and salvage for the riderless-bicycle graph (see docs/bag.md)."""
