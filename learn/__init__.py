"""learn: not built yet (see the issues)."""
