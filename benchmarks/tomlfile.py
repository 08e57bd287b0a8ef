"""Reading the suite's TOML data files (cases, suites, baselines) with clear errors."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any


def read_toml(path: Path, error: type[ValueError], what: str) -> tuple[dict[str, Any], bytes]:
    """Return the parsed table and the raw bytes of ``path``.

    A missing file or invalid TOML raises ``error`` naming the file (``what`` says which
    kind of file it should have been, e.g. ``"case"``).
    """
    try:
        raw = path.read_bytes()
        return tomllib.loads(raw.decode("utf-8")), raw
    except FileNotFoundError:
        raise error(f"{path}: no such {what} file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{path}: not valid TOML: {exc}") from None
