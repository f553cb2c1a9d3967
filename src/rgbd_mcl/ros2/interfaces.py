"""ROS 2 message classes for the node, the player and their tests, with or without a ROS install.

std, geometry, sensor and nav messages come from the ROS 2 install rclpy runs on: a sourced one, or
the pip wheels of the ``ros2`` extra. ``tf2_msgs/TFMessage`` (``/tf``) and ``nav2_msgs/ParticleCloud`` have
no wheel: when they do not import, they are generated once from their definitions (``definitions/``) by
ROS 2's own interface generators (rosidl, through CMake and the C compiler, about 15 s each) into
``<cache>/ros2-interfaces/<key>/`` and loaded from there. The key hashes the definitions, the Python and
the ROS prefix, so a new ROS or Python gets its own build. A sourced ROS install's own packages always win.
"""

from __future__ import annotations

import array
import ctypes
import fcntl
import hashlib
import importlib
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
from functools import cache
from pathlib import Path
from typing import Any

from rgbd_mcl.errors import ConfigError

#: The packages generated when missing: (name, message files, packages their fields use).
GENERATED: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "tf2_msgs": (("TFMessage",), ("geometry_msgs",)),
    "nav2_msgs": (("Particle", "ParticleCloud"), ("geometry_msgs", "std_msgs")),
}
_DEFINITIONS = Path(__file__).with_name("definitions")
_EXTRA = "pip install 'rgbd-mcl[ros2]'"


def require_rclpy() -> Any:
    """The rclpy module, or a ConfigError naming what to install."""
    try:
        import rclpy
    except ImportError as error:
        raise ConfigError(f"the ROS 2 node needs rclpy: source a ROS 2 install, or {_EXTRA} ({error})") from error
    return rclpy


@cache
def message_class(name: str) -> Any:
    """The rclpy class of ``pkg/msg/Name`` (or ``pkg/srv/Name``), e.g. ``sensor_msgs/msg/Image``."""
    pkg, kind, type_name = _split(name)
    if pkg in GENERATED:
        ensure_generated(pkg)
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
        return getattr(module, type_name)
    except (ImportError, AttributeError) as error:
        raise ConfigError(f"ROS 2 type {name}: not found in this ROS 2 install ({error})") from error


class RclpyTypes:
    """rgbd_mcl.rosmsg's ``types`` for rclpy: type names to rclpy classes, uint8[] data as array.array
    (which rclpy takes without checking each byte in Python)."""

    def __call__(self, name: str) -> Any:
        return message_class(name)

    @staticmethod
    def octets(data: Any) -> array.array[int]:
        return array.array("B", data.tobytes())


def _split(name: str) -> tuple[str, str, str]:
    parts = name.split("/")
    if len(parts) != 3 or parts[1] not in ("msg", "srv"):
        raise ConfigError(f"ROS 2 type {name!r}: expected pkg/msg/Name or pkg/srv/Name")
    return parts[0], parts[1], parts[2]


@cache
def ensure_generated(pkg: str) -> Path | None:
    """Make ``pkg`` (one of GENERATED) importable; returns the folder it was generated into, or None when
    the ROS install has its own."""
    if pkg not in GENERATED:
        raise ConfigError(f"{pkg}: rgbd-mcl generates only {', '.join(GENERATED)}")
    try:
        importlib.import_module(f"{pkg}.msg")
        return None
    except ImportError:
        pass
    prefix = generated_prefix(pkg)
    if not (prefix / "done").exists():
        _build(pkg, prefix)
    load_prefix(prefix)
    return prefix


def ros_prefixes() -> list[Path]:
    """The install prefixes of ROS 2: AMENT_PREFIX_PATH (a sourced install), else this Python's own prefix
    when the pip wheels put ROS there."""
    listed = [Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    own = Path(sys.prefix)
    if (own / "share" / "ament_index").is_dir() and own not in listed:
        listed.append(own)
    return listed


def generated_prefix(pkg: str) -> Path:
    """Where ``pkg`` is (or will be) generated: keyed by its definitions, this Python and the ROS prefixes."""
    from rgbd_mcl._cache import cache_root

    digest = hashlib.sha256()
    for path in sorted((_DEFINITIONS / pkg).rglob("*.msg")) + sorted(_DEFINITIONS.glob("*.in")):
        digest.update(path.name.encode() + path.read_bytes())
    root = cache_root() / "ros2-interfaces"
    ros = [str(p) for p in ros_prefixes() if root not in p.parents]  # not the packages generated here
    digest.update(f"{sys.version_info[:2]}|{sys.prefix}|{os.pathsep.join(ros)}".encode())
    return root / f"{pkg}-{digest.hexdigest()[:16]}"


def load_prefix(prefix: Path) -> None:
    """Import a generated package from ``prefix``: its Python folder on sys.path and its libraries loaded
    first by path, so that rmw's later dlopen of a type support library by name finds it loaded (the
    dynamic loader reads LD_LIBRARY_PATH only at start-up)."""
    for site in sorted(prefix.glob("lib/python3*/site-packages")) + sorted(prefix.glob("local/lib/python3*/dist-packages")):
        if str(site) not in sys.path:
            sys.path.insert(0, str(site))
    for library in sorted((prefix / "lib").glob("lib*.so")):
        ctypes.CDLL(str(library), mode=ctypes.RTLD_GLOBAL)
    ament = os.environ.get("AMENT_PREFIX_PATH", "")
    if str(prefix) not in ament.split(os.pathsep):
        os.environ["AMENT_PREFIX_PATH"] = os.pathsep.join(p for p in (str(prefix), ament) if p)
    importlib.invalidate_caches()


def _build(pkg: str, prefix: Path) -> None:
    """Generate, compile and install ``pkg`` into ``prefix`` (under a lock: two nodes may start at once)."""
    cmake = shutil.which("cmake", path=str(Path(sys.executable).parent)) or shutil.which("cmake")
    if cmake is None:
        raise ConfigError(f"generating {pkg} needs CMake and ROS 2's interface generators: {_EXTRA}")
    prefixes = ros_prefixes()
    if not prefixes:
        raise ConfigError(f"generating {pkg}: no ROS 2 prefix found (AMENT_PREFIX_PATH is empty); source a "
                          f"ROS 2 install, or {_EXTRA}")
    prefix.parent.mkdir(parents=True, exist_ok=True)
    with open(prefix.parent / f"{prefix.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if (prefix / "done").exists():
            return
        shutil.rmtree(prefix, ignore_errors=True)
        with tempfile.TemporaryDirectory(prefix=f"rgbd-mcl-{pkg}-") as work:
            source = Path(work) / pkg
            _write_package(pkg, source)
            env = dict(os.environ, AMENT_PREFIX_PATH=os.pathsep.join(map(str, prefixes)),
                       LD_LIBRARY_PATH=os.pathsep.join([str(p / "lib") for p in prefixes]
                                                       + [os.environ.get("LD_LIBRARY_PATH", "")]))
            include = sysconfig.get_paths()["include"]
            steps = [
                [cmake, "-S", str(source), "-B", str(Path(work) / "build"), f"-DCMAKE_INSTALL_PREFIX={prefix}",
                 f"-DCMAKE_INSTALL_RPATH={prefix / 'lib'}", f"-DCMAKE_PREFIX_PATH={';'.join(map(str, prefixes))}",
                 f"-DPython3_EXECUTABLE={sys.executable}", f"-DPython3_INCLUDE_DIR={include}",
                 "-DBUILD_TESTING=OFF", "-DCMAKE_BUILD_TYPE=Release"],
                [cmake, "--build", str(Path(work) / "build"), "-j", str(min(4, os.cpu_count() or 1))],
                [cmake, "--install", str(Path(work) / "build")],
            ]
            for step in steps:
                done = subprocess.run(step, check=False, env=env, capture_output=True, text=True)
                if done.returncode != 0:
                    shutil.rmtree(prefix, ignore_errors=True)
                    tail = (done.stdout + done.stderr).strip().splitlines()[-12:]
                    raise ConfigError(f"generating {pkg} failed at '{' '.join(step[:3])} ...':\n" + "\n".join(tail))
        (prefix / "done").write_text("ok\n", encoding="utf-8")


def _write_package(pkg: str, folder: Path) -> None:
    """The ament package of ``pkg``: its message files, package.xml and CMakeLists.txt from the templates."""
    messages, deps = GENERATED[pkg]
    (folder / "msg").mkdir(parents=True)
    for message in messages:
        shutil.copy(_DEFINITIONS / pkg / "msg" / f"{message}.msg", folder / "msg")
    fill = {"@PKG@": pkg, "@DEPS@": " ".join(deps), "@MSGS@": " ".join(f'"msg/{m}.msg"' for m in messages),
            "@DEPENDS@": "\n".join(f"  <depend>{d}</depend>" for d in deps)}
    for template, target in (("CMakeLists.txt.in", "CMakeLists.txt"), ("package.xml.in", "package.xml")):
        text = (_DEFINITIONS / template).read_text(encoding="utf-8")
        for key, value in fill.items():
            text = text.replace(key, value)
        (folder / target).write_text(text, encoding="utf-8")
