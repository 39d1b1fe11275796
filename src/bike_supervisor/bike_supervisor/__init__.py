"""Safety supervisor of the riderless bicycle: modes, transitions, command-gate limits."""
