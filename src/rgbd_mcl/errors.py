"""The package's own exception types; only the CLI turns them into messages and exit codes."""


#: Characters of a third-party library's error kept in one of ours: enough to say what, not a dump.
BRIEF = 200


def brief(error: BaseException) -> str:
    """Another library's error on one line, cut to BRIEF characters, for a message that names our file."""
    text = " ".join(str(error).split()) or type(error).__name__
    return text if len(text) <= BRIEF else text[: BRIEF - 3] + "..."


def os_error_message(error: OSError) -> str:
    """An OSError as ``file: why`` on one line; only the why where the error names no file."""
    names = [str(n) for n in (error.filename, error.filename2) if n is not None]
    why = error.strerror or " ".join(str(error).split()) or type(error).__name__
    return ": ".join([*names, why])


class RgbdMclError(Exception):
    """Base class: every error the package raises on bad input or configuration."""


class MapFormatError(RgbdMclError):
    """A map file (PLY, PCD, NPZ) is missing, truncated or holds unexpected fields."""


class DatasetError(RgbdMclError):
    """A dataset (frames, timestamps, poses, intrinsics) is missing or inconsistent."""


class ConfigError(RgbdMclError):
    """An option or parameter is outside what the algorithm accepts."""


class WorkerError(RgbdMclError):
    """A parallel worker raised; the original exception is chained as ``__cause__``."""
