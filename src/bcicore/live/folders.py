"""The output folder and the address file of the live commands (what calibrate and
session share before anything starts)."""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import ValidationError

__all__ = ["check_out_folder", "write_url"]


def check_out_folder(folder: Path) -> None:
    """Refuse an output folder that cannot be written, before anything starts."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".bcicore-probe-{os.getpid()}"
        probe.write_bytes(b"\0" * 4096)
        probe.unlink()
    except OSError as exc:
        raise ValidationError("--out", "a folder that can be created and written",
                              f"{folder} ({type(exc).__name__}: {exc})") from None
    if (folder / "recording" / "recording.json").exists():
        raise ValidationError("--out", "a folder without a recording", f"{folder} holds "
                              "one already (choose a new folder)")


def write_url(path: str | None, url: str) -> None:
    """Write the page's address to ``path`` (atomically: a reader never sees half)."""
    if path:
        tmp = Path(path).with_name(Path(path).name + ".tmp")
        tmp.write_text(url + "\n")
        os.replace(tmp, path)
