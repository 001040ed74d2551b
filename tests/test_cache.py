"""The compile cache (brachium.models.compile_cache): reuse, verification before loading,
fallbacks for unusable directories, stale temporaries and concurrent processes."""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

import brachium.models as bm
from brachium.models import compile_cache
from brachium.models.compiled import compile_model

DT = 1e-3
U = np.array([1.0, -2.0])


@pytest.fixture(scope="module")
def bare() -> bm.Model:
    return bm.arm(muscles=False)


@pytest.fixture(scope="module")
def reference(bare, tmp_path_factory) -> np.ndarray:
    """One step of the bare arm on CasADi's virtual machine."""
    return compile_model(bare, dt=DT, backend="casadi").step(bare.x0, U)


@pytest.fixture
def cache(tmp_path, monkeypatch) -> Path:
    """A private cache directory, and a private per-user fallback directory."""
    monkeypatch.setenv("BRACHIUM_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(compile_cache, "_fallback_dir", lambda: tmp_path / "fallback")
    return tmp_path / "cache"


@pytest.fixture
def calls(compiler_calls) -> list[list[str]]:
    """The compiler invocations."""
    return compiler_calls


def entries(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir())


def test_reused(bare, cache, calls, reference) -> None:
    first = compile_model(bare, dt=DT)
    assert len(calls) == 1 and first.library_path.parent == cache
    name = first.library_path.name
    assert entries(cache) == [name, f"{name}.sha256"]  # no temporaries left
    mtime = first.library_path.stat().st_mtime_ns
    second = compile_model(bare, dt=DT)
    assert len(calls) == 1, "the second compile_model must reuse the cached library"
    assert second.library_path == first.library_path
    assert second.library_path.stat().st_mtime_ns == mtime
    np.testing.assert_allclose(second.step(bare.x0, U), reference, rtol=1e-12, atol=1e-12)
    compile_model(bare, dt=2 * DT)  # another dt is another library
    assert len(calls) == 2


@pytest.mark.parametrize("damage", ["truncated", "garbage", "no-checksum", "bad-checksum",
                                    "unreadable"])
def test_damaged_entry_rebuilt(damage, bare, cache, calls, reference) -> None:
    path = compile_model(bare, dt=DT).library_path
    data = path.read_bytes()
    checksum = Path(f"{path}.sha256")
    path.unlink()  # never overwrite in place: this process has the library mapped
    if damage == "truncated":  # an ELF header, then nothing: dlopen would SIGBUS
        path.write_bytes(data[:4096])
    elif damage == "garbage":
        path.write_bytes(os.urandom(4096))
    elif damage == "no-checksum":
        path.write_bytes(data)
        checksum.unlink()
    elif damage == "bad-checksum":
        path.write_bytes(data)
        checksum.write_text("0" * 64 + "\n")
    else:
        path.write_bytes(data)
        path.chmod(0)
        if os.access(path, os.R_OK):  # root reads anything: take the checksum away instead
            checksum.chmod(0)
            if os.access(checksum, os.R_OK):
                checksum.unlink()
    rebuilt = compile_model(bare, dt=DT)
    assert len(calls) == 2
    assert rebuilt.library_path == path
    assert path.read_bytes()[:4] == b"\x7fELF"
    assert compile_cache._verified(path)
    np.testing.assert_allclose(rebuilt.step(bare.x0, U), reference, rtol=1e-12, atol=1e-12)


def test_foreign_library_rebuilt(bare, cache, calls, reference) -> None:
    """A valid library with a matching checksum but the wrong functions: rebuilt, loaded."""
    other = compile_model(bm.arm(), dt=DT).library_path
    path = compile_model(bare, dt=DT).library_path  # loaded by this process already
    path.unlink()
    shutil.copyfile(other, path)
    Path(f"{path}.sha256").write_text(Path(f"{other}.sha256").read_text())
    rebuilt = compile_model(bare, dt=DT)
    assert len(calls) == 3
    assert rebuilt.backend == "c"
    np.testing.assert_allclose(rebuilt.step(bare.x0, U), reference, rtol=1e-12, atol=1e-12)


def test_uncreatable_directory_falls_back(bare, tmp_path, monkeypatch, calls,
                                          reference) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("BRACHIUM_CACHE_DIR", str(blocker / "cache"))
    fallback = tmp_path / "fallback"
    monkeypatch.setattr(compile_cache, "_fallback_dir", lambda: fallback)
    with pytest.warns(RuntimeWarning, match="is not writable; using .*fallback"):
        c = compile_model(bare, dt=DT)
    assert c.backend == "c" and c.library_path.parent == fallback
    np.testing.assert_allclose(c.step(bare.x0, U), reference, rtol=1e-12, atol=1e-12)
    again = compile_model(bare, dt=DT)  # found in the fallback: no build, no warning
    assert len(calls) == 1 and again.library_path == c.library_path


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0,
                    reason="root writes into read-only directories")
def test_read_only_directory_falls_back(bare, cache, calls) -> None:
    cache.mkdir()
    cache.chmod(0o500)
    try:
        with pytest.warns(RuntimeWarning, match="is not writable"):
            c = compile_model(bare, dt=DT)
        assert c.backend == "c" and c.library_path.parent != cache
    finally:
        cache.chmod(0o700)


def test_read_only_directory_with_valid_entry_is_used(bare, cache, calls,
                                                      monkeypatch) -> None:
    path = compile_model(bare, dt=DT).library_path
    monkeypatch.setattr(compile_cache, "_writable_dir", lambda d: False)
    again = compile_model(bare, dt=DT)  # no warning: nothing needs writing
    assert again.library_path == path and len(calls) == 1


def test_no_writable_directory_falls_back_to_casadi(bare, cache, monkeypatch,
                                                    reference) -> None:
    monkeypatch.setattr(compile_cache, "_writable_dir", lambda d: False)
    with pytest.warns(RuntimeWarning, match="falling back to CasADi's virtual machine"):
        c = compile_model(bare, dt=DT)
    assert c.backend == "casadi"
    np.testing.assert_allclose(c.step(bare.x0, U), reference, rtol=1e-12, atol=1e-12)
    with pytest.raises(compile_cache.CacheUnavailableError, match="BRACHIUM_CACHE_DIR"):
        compile_model(bare, dt=DT, backend="c")


def test_stale_temporaries_removed(bare, cache, calls) -> None:
    cache.mkdir()
    stale, fresh = cache / ".0123456789abcdef-x.so.tmp", cache / ".fedcba9876543210-y.so.tmp"
    for p in (stale, fresh):
        p.write_bytes(b"partial")
    old = time.time() - 2 * compile_cache.STALE_TMP_S
    os.utime(stale, (old, old))
    compile_model(bare, dt=DT)
    assert not stale.exists()
    assert fresh.exists()  # perhaps another process compiling right now


def _child(cache: str, barrier, queue, truncate: bool) -> None:
    """Spawned process: compile the bare arm and report one step (or the error)."""
    os.environ["BRACHIUM_CACHE_DIR"] = cache
    try:
        if truncate:  # an ELF-looking but truncated entry, replaced (not written in place)
            for so in Path(cache).glob("*.so"):
                data = so.read_bytes()[:200]
                so.unlink()
                so.write_bytes(data)
        model = bm.arm(muscles=False)
        if barrier is not None:
            barrier.wait(timeout=60)
        c = compile_model(model, dt=DT)
        queue.put((c.backend, c.step(model.x0, U).tolist()))
    except BaseException as err:  # report, don't hang the parent
        queue.put(("error", repr(err)))


def test_four_processes(bare, cache, reference) -> None:
    """Four processes compiling at once all succeed; a truncated entry is rebuilt."""
    ctx = mp.get_context("spawn")
    barrier, queue = ctx.Barrier(4), ctx.Queue()
    procs = [ctx.Process(target=_child, args=(str(cache), barrier, queue, False))
             for _ in range(4)]
    for proc in procs:
        proc.start()
    results = [queue.get(timeout=180) for _ in procs]
    for proc in procs:
        proc.join(timeout=60)
    for backend, x in results:
        assert backend == "c", x
        np.testing.assert_allclose(x, reference, rtol=1e-12, atol=1e-12)
    (so,) = cache.glob("*.so")
    assert entries(cache) == [so.name, f"{so.name}.sha256"]  # no temporaries left
    assert compile_cache._verified(so)

    proc = ctx.Process(target=_child, args=(str(cache), None, queue, True))
    proc.start()
    backend, x = queue.get(timeout=180)
    proc.join(timeout=60)
    assert backend == "c", x
    np.testing.assert_allclose(x, reference, rtol=1e-12, atol=1e-12)
    assert so.stat().st_size > 200 and compile_cache._verified(so)
