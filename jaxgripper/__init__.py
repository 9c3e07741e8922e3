"""jaxgripper: not built yet (see the issues)."""
