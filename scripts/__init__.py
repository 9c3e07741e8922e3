"""The `tendonsim` command line: thin entry points, reports and plots. No physics here."""
