"""Command-line helpers that are not rule scripts (python -m mps.tools.<name>)."""
from pathlib import Path


def existing_dir(parser, path, what, must_hold=None):
    """`path` as a Path if it is a directory (holding `must_hold` files, a glob, if given);
    else the parser's error: exit 2 with what was expected, nothing read or written."""
    p = Path(path)
    if not p.is_dir():
        parser.error(f"{what} {p} is not a directory")
    if must_hold is not None and not any(p.glob(must_hold)):
        parser.error(f"{what} {p} holds no {must_hold}")
    return p
