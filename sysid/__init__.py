"""sysid: not built yet (see the issues)."""
