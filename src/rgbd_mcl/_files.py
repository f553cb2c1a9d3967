"""Files replaced whole: what the package writes appears complete or not at all; a command's new output
never lands on a file that appeared while it ran."""

from __future__ import annotations

import errno
import os
import secrets
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from rgbd_mcl.errors import ConfigError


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
    with _written(path, os.replace) as tmp:
        yield tmp


@contextmanager
def creating(path: str | os.PathLike[str]) -> Iterator[Path]:
    """``replacing`` for an output that must be new: the block writes the hidden file (with any writer, one
    that replaces files itself too), which becomes ``path`` only if nothing is there by then. A file that
    appeared there while the command ran (a second run, the user) is left as it is: the result is kept
    under a free name beside it, and the ConfigError says where."""
    with _written(path, _publish_new) as tmp:
        yield tmp


@contextmanager
def _written(path: str | os.PathLike[str], publish: Callable[[Path, Path], object]) -> Iterator[Path]:
    """The hidden file the block writes, then ``publish(tmp, target)``; the file is gone afterwards either way."""
    target = Path(path)
    tmp = _hidden_beside(target)
    try:
        with writing_named(target, tmp):
            yield tmp
            publish(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)


def _publish_new(tmp: Path, target: Path) -> None:
    if not _link_new(tmp, target):
        kept = _free_name(tmp, target)
        raise ConfigError(f"{target}: appeared while this ran; left as it is (nothing is overwritten), "
                          f"the result is in {kept}")


def _hidden_beside(target: Path) -> Path:
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.{secrets.token_hex(4)}.tmp{target.suffix}")
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))  # the umask applies, as to open()
    return tmp


#: What os.link raises on a file system without hard links (FAT, some network ones).
_NO_LINKS = frozenset({errno.EPERM, errno.EOPNOTSUPP, errno.ENOTSUP, errno.EMLINK, errno.ENOSYS})


def _link_new(tmp: Path, target: Path) -> bool:
    """``tmp`` linked as ``target`` unless something is there (False); atomic where the file system has hard
    links, else checked just before a rename."""
    try:
        os.link(tmp, target)
    except FileExistsError:
        return False
    except OSError as e:
        if e.errno not in _NO_LINKS:
            raise
        if os.path.lexists(target):
            return False
        os.replace(tmp, target)
    return True


def _free_name(tmp: Path, target: Path) -> Path:
    """``tmp`` linked (or renamed) as ``target``'s stem with the first free ``-N`` (N >= 2)."""
    for n in range(2, 100_000):
        kept = target.with_name(f"{target.stem}-{n}{target.suffix}")
        if _link_new(tmp, kept):
            return kept
    raise FileExistsError(f"{target}: no free name beside it for the result")
