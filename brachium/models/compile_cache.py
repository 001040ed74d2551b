"""The content-addressed disk cache of compiled shared libraries, and the C compiler behind it.

One entry is ``<sha256>.so`` plus ``<sha256>.so.sha256``, the hex digest of the library's bytes.
The key hashes the C source, the compiler flags, the compiler's path and ``--version`` line,
and the CasADi version and git revision, so an entry is never reused for another build.

Guarantees (tested in ``tests/test_cache.py``):

- **Never a partial file.** The compiler writes a unique temporary file in the cache directory;
  its checksum file is written (also through a temporary file and :func:`os.replace`) before
  the library is renamed over the entry. Processes compiling the same library at once each
  rename a complete file; the last rename wins.
- **Verified before loading.** An entry is loaded only if its checksum file exists and matches
  the library's bytes; otherwise it is rebuilt and replaced (a new inode: a process that has
  the old file mapped keeps its mapping). A truncated library is therefore never passed to
  ``dlopen``, which would raise SIGBUS. An entry that verifies but is the wrong library
  (missing symbols) is rebuilt as well, and the rebuilt copy is loaded under a unique name,
  because ``dlopen`` returns a library already loaded from the same path.
- **An unusable directory is not fatal.** If the cache directory cannot be created or written,
  a per-user directory under the system temporary directory is used, with a
  :class:`RuntimeWarning` that names both; if that fails too, :class:`CacheUnavailableError`
  is raised (the callers then fall back to CasADi's virtual machine, with a warning:
  :func:`build_or_fall_back`, the one place where a failed build turns into a fallback).
- **Stale temporaries are removed.** Temporary files older than :data:`STALE_TMP_S` (left by a
  killed compiler) are deleted whenever a library is built.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TypeVar

import casadi as ca

from brachium.errors import BrachiumError

__all__ = [
    "STALE_TMP_S",
    "CacheUnavailableError",
    "CompilationError",
    "build",
    "build_or_fall_back",
    "cache_dir",
    "find_compiler",
]

#: Age [s] above which a ``*.tmp`` file in the cache directory counts as left by a dead process.
STALE_TMP_S = 600.0
_ELF_MAGIC = b"\x7fELF"
_loaded: set[str] = set()  # library paths this process has passed to dlopen


class CompilationError(BrachiumError, RuntimeError):
    """The C compiler failed on the generated code."""


class CacheUnavailableError(BrachiumError, OSError):
    """Neither the cache directory nor the per-user temporary fallback is writable."""


def cache_dir() -> Path:
    """The directory holding compiled libraries (created on demand).

    ``$BRACHIUM_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/brachium/compiled``, else
    ``~/.cache/brachium/compiled``. Read on every call, so changing the variable takes effect
    for the next compilation.
    """
    env = os.environ.get("BRACHIUM_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join("~", ".cache")
    return Path(base).expanduser() / "brachium" / "compiled"


def _fallback_dir() -> Path:
    """A per-user cache under the system temporary directory (mode 0700, owned by the user)."""
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return Path(tempfile.gettempdir()) / f"brachium-{uid}" / "compiled"


def find_compiler() -> str | None:
    """Absolute path of the C compiler: ``$CC``, ``cc``, ``gcc`` or ``clang``, or None."""
    for name in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if name:
            path = shutil.which(name)
            if path:
                return path
    return None


@functools.lru_cache(maxsize=8)
def compiler_identity(compiler: str) -> str:
    """First line of ``<compiler> --version`` with the resolved path (part of the cache key)."""
    try:
        out = subprocess.run([compiler, "--version"], capture_output=True, text=True,
                             timeout=30, check=False).stdout
    except (OSError, subprocess.SubprocessError):
        out = ""
    return f"{os.path.realpath(compiler)}: {out.splitlines()[0] if out else '?'}"


def run_compiler(cmd: list[str]) -> None:
    """Run the compiler (a separate function so that tests can count the invocations)."""
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise CompilationError(
            f"C compiler failed (exit {proc.returncode}): {' '.join(cmd)}\n{proc.stderr[-4000:]}"
        )


def cache_key(source: str, flags: Sequence[str], compiler: str) -> str:
    """The sha256 hex digest naming the library built from ``source`` with ``flags``."""
    return hashlib.sha256("\0".join([
        source, " ".join(flags), compiler_identity(compiler), ca.__version__,
        ca.CasadiMeta.git_revision(),
    ]).encode()).hexdigest()


def _digest(path: Path) -> str:
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


_verified_files: dict[str, tuple[int, int, int, int]] = {}  # path -> (dev, ino, size, mtime)


def _verified(path: Path) -> bool:
    """Whether ``path`` is an ELF file whose bytes match its checksum file.

    A file this process verified before and that is still the same file (device, inode, size,
    modification time) is not hashed again.
    """
    try:
        st = os.stat(path)
        identity = (st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)
        if _verified_files.get(str(path)) == identity:
            return True
        expected = Path(f"{path}.sha256").read_text().strip()
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError:  # missing, unreadable
        return False
    good = data[:4] == _ELF_MAGIC and hashlib.sha256(data).hexdigest() == expected
    if good:
        _verified_files[str(path)] = identity
    return good


def _dlopen(path: Path, check: Callable[[ctypes.CDLL], None]) -> ctypes.CDLL:
    """Load ``path`` and run ``check`` on it (which raises OSError/AttributeError if unfit).

    A path this process loaded before is loaded through a unique copy: ``dlopen`` would return
    the library already mapped from that path, not the file now there.
    """
    target = str(path)
    if target in _loaded:
        try:  # beside the entry (the cache directory is writable: it was just built there)
            fd, copy = tempfile.mkstemp(prefix=".reload-", suffix=".so.tmp", dir=path.parent)
        except OSError:
            fd, copy = tempfile.mkstemp(prefix="brachium-reload-", suffix=".so")
        os.close(fd)
        shutil.copyfile(path, copy)
        try:
            lib = ctypes.CDLL(copy)
        finally:
            os.unlink(copy)  # the mapping stays valid
    else:
        lib = ctypes.CDLL(target)
        _loaded.add(target)
    check(lib)
    return lib


def _remove_stale(directory: Path) -> None:
    now = time.time()
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return
    for entry in entries:
        if entry.name.endswith(".tmp"):
            try:
                if now - entry.stat().st_mtime > STALE_TMP_S:
                    os.unlink(entry.path)
            except OSError:
                pass


def _writable_dir(directory: Path) -> bool:
    try:
        directory.mkdir(parents=True, exist_ok=True, mode=0o700)
    except OSError:
        return False
    return os.access(directory, os.W_OK | os.X_OK)


def _build_dir(preferred: Path) -> Path:
    """The directory to build in: ``preferred`` if writable, else the per-user fallback."""
    if _writable_dir(preferred):
        return preferred
    fallback = _fallback_dir()
    if _writable_dir(fallback):
        st = fallback.stat()
        owner_ok = not hasattr(os, "getuid") or st.st_uid == os.getuid()
        if owner_ok and not fallback.is_symlink() and not (st.st_mode & 0o022):
            warnings.warn(
                f"brachium compile cache {preferred} is not writable; using {fallback} "
                "instead (set $BRACHIUM_CACHE_DIR to a writable directory)",
                RuntimeWarning, stacklevel=4,
            )
            return fallback
    raise CacheUnavailableError(
        f"neither the compile cache {preferred} nor the fallback {fallback} is writable; "
        "set $BRACHIUM_CACHE_DIR to a writable directory"
    )


def _compile_into(directory: Path, key: str, source: str, flags: Sequence[str],
                  compiler: str, libs: Sequence[str]) -> Path:
    """Compile ``source`` into ``directory/<key>.so`` (+ checksum) atomically."""
    _remove_stale(directory)
    path = directory / f"{key}.so"
    with tempfile.TemporaryDirectory(prefix="brachium-cg-") as tmp:
        c_file = Path(tmp) / "brachium_gen.c"
        c_file.write_text(source)
        fd, tmp_so = tempfile.mkstemp(prefix=f".{key[:16]}-", suffix=".so.tmp", dir=directory)
        os.close(fd)
        fd, tmp_sum = tempfile.mkstemp(prefix=f".{key[:16]}-", suffix=".sha256.tmp",
                                       dir=directory)
        os.close(fd)
        try:
            run_compiler([compiler, *flags, str(c_file), "-o", tmp_so, *libs])
            Path(tmp_sum).write_text(_digest(Path(tmp_so)) + "\n")
            os.chmod(tmp_so, 0o755)
            os.chmod(tmp_sum, 0o644)
            os.replace(tmp_sum, f"{path}.sha256")  # the checksum first: a reader that sees
            os.replace(tmp_so, path)               # the new library sees its checksum
        except BaseException:
            Path(tmp_so).unlink(missing_ok=True)
            Path(tmp_sum).unlink(missing_ok=True)
            raise
    return path


def build(source: str | Callable[[], str], flags: Sequence[str], compiler: str,
          check: Callable[[ctypes.CDLL], None], libs: Sequence[str] = ("-lm",),
          key: str | None = None) -> tuple[ctypes.CDLL, Path]:
    """The loaded library compiled from ``source`` (reused from the cache when verified).

    Args:
        source: the complete C source, or a function returning it, called only when the
            library must be built (then ``key`` is required).
        flags: compiler flags (part of the key).
        compiler: path of the C compiler.
        check: called on the loaded library; raises OSError or AttributeError if the library
            is not the expected one (then it is rebuilt once).
        libs: linker arguments placed after the source.
        key: text that determines the source exactly (e.g. a serialized CasADi function),
            hashed instead of the source so that a cache hit needs no code generation; the
            flags, compiler and CasADi version are added to it.

    Returns:
        The library and the path of the cache entry.

    Raises:
        CompilationError: the compiler failed.
        CacheUnavailableError: no writable cache directory for a needed build.
    """
    if key is None:
        if callable(source):
            raise TypeError("a lazily generated source needs a key")
        key = cache_key(source, flags, compiler)
    else:
        key = cache_key("key:" + key, flags, compiler)
    preferred = cache_dir()
    for directory in (preferred, _fallback_dir()):
        path = directory / f"{key}.so"
        if _verified(path):
            try:
                return _dlopen(path, check), path
            except (OSError, AttributeError):
                break  # a foreign library with a matching checksum: rebuild
    directory = _build_dir(preferred)
    text = source() if callable(source) else source
    path = _compile_into(directory, key, text, flags, compiler, libs)
    return _dlopen(path, check), path


_Built = TypeVar("_Built")


def build_or_fall_back(make: Callable[[], _Built], *, what: str, fallback: str,
                       required: bool = False) -> _Built | None:
    """``make()`` (a call of :func:`build`), or None with a :class:`RuntimeWarning` when the
    library cannot be had.

    The one compile-or-warn-and-fall-back of brachium: the compiled models' libraries, their
    SIMD kernels, the schedule rollout and the compiled NLP are all built through it. A build
    fails when the C source cannot be written or compiled (:class:`CompilationError`), no
    cache directory is writable (:class:`CacheUnavailableError`), or the library still fails
    its check once rebuilt (``OSError``, ``AttributeError``). The warning reads
    ``brachium.compile: no <what> (<reason>); <fallback>``.

    Args:
        make: builds and loads the library, e.g. ``lambda: build(source, flags, compiler,
            check)``.
        what: what the caller goes without (``"compiled library"``, ``"SIMD batch kernel"``).
        fallback: what the caller does instead (``"falling back to CasADi's virtual machine
            (backend='casadi')"``).
        required: re-raise the error instead of warning (``backend="c"``).

    Returns:
        What ``make`` returned, or None (after the warning).
    """
    try:
        return make()
    except (CompilationError, CacheUnavailableError, OSError, AttributeError) as err:
        if required:
            raise
        warnings.warn(f"brachium.compile: no {what} ({err}); {fallback}", RuntimeWarning,
                      stacklevel=4)
        return None
