"""Command-line helpers that are not rule scripts (python -m mps.tools.<name>)."""
