"""Files replaced whole: what the package writes appears complete or not at all."""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def writing_named(path: str | os.PathLike[str], stand_in: Path | None = None) -> Iterator[None]:
    """An OSError of the block that names no file (a full disk's "No space left on device"), or names
    ``stand_in`` (a hidden temporary written for ``path``), names ``path``."""
    try:
        yield
    except OSError as e:
        if e.filename is not None and (stand_in is None or e.filename not in (str(stand_in), stand_in)):
            raise
        raise OSError(e.errno, e.strerror or str(e), str(path)) from e


@contextmanager
def replacing(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A new file beside ``path`` for the block to write; renamed over ``path`` when the block ends, and
    removed if it raises, so a reader or an interrupted run never sees half a file. Its name is hidden,
    unique and made with O_EXCL (never a file of the user's, as a fixed ``NAME.tmp`` could be), and ends in
    ``path``'s suffix (writers such as laspy's pick the format from it). Missing parent folders are made."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.{secrets.token_hex(4)}.tmp{target.suffix}")
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))  # the umask applies, as to open()
    try:
        with writing_named(target, tmp):
            yield tmp
            os.replace(tmp, target)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
