"""Reading a YAML file with one shape of error for every file kind the project loads.

Part, cell, recipe, stack and camera-info files are all read here, so an unreadable file, bytes that are not
UTF-8 or broken YAML give the same message everywhere, naming the file kind, the path and (for YAML) the line
and column. Each loader passes its own error class, so callers keep catching ``PartError``, ``CellError``, ...
The plant (``sim_bridge``) keeps its own reader: it does not import the project's code beyond ``cell``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

__all__ = ["read_yaml"]


def read_yaml(path: str | Path, error: type[Exception], what: str,
              loader: type[yaml.SafeLoader] = yaml.SafeLoader) -> Any:
    """The YAML document in ``path`` (None for an empty file).

    Raises ``error(message)`` for a file that cannot be read, is not UTF-8 text (a BOM is allowed) or is not
    valid YAML; ``what`` names the kind of file in the message, e.g. ``"part file"``. ``loader`` must be
    :class:`yaml.SafeLoader` or a subclass of it (e.g. one that refuses duplicate keys).
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8-sig")
    except OSError as exc:
        raise error(f"cannot read {what} {path}: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise error(f"{what} {path} is not UTF-8 text (byte {exc.start}: {exc.reason})") from exc
    try:
        return yaml.load(text, Loader=loader)  # noqa: S506 (SafeLoader or a subclass of it)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark is not None else ""
        raise error(f"{what} {path} is not valid YAML: {' '.join(str(problem).split())}{where}") from exc
