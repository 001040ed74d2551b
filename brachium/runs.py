"""The one writer of run directories.

Every command that writes results (``simulate``, ``optimise``, ``stiffness``, and the commands
to come: ``train``, ``evaluate``, ``compare``, ``sweep``) writes them through
:func:`run_directory`::

    out = check_output_directory(args.out)          # before any work: exit 2, nothing created
    ...validate every option, build the model...
    with run_directory(out, command="simulate", argv=argv) as run:
        run.summary(model=model.name)               # merged into summary.json, kept on interrupt
        traj = simulate(...)
        run.save_trajectory(traj)                   # trajectory.npz + .json, with the run id
        run.save_figure("hand_path", fig)           # figures/hand_path.png, with the run id
        run.write_json("extra.json", data)          # atomic, with the run id
        run.summary(complete=traj.complete)
    return run.exit_code                            # 0, 1 (incomplete), 130/143 (interrupted)

A run has a run id (``20261214T171200-3fa9c1``: UTC start time and random hex) that every file
carries: ``summary.json`` has ``run_id``, a trajectory's ``.json`` has it in its metadata, a JSON
object written by :meth:`RunDirectory.write_json` gets a ``run_id`` key, figures carry it in
their PNG metadata and text files end with a ``run_id`` line. ``summary.json`` also records
``command``, ``argv``, ``brachium_version``, ``started_utc``, ``finished_utc``, ``complete``,
``interrupted`` (with ``signal``), ``mode``, ``destination`` and ``files``.

Two modes:

``mode="replace"`` (the default: one-shot commands)
    The run is written into a hidden sibling ``.<name>.tmp-<run_id>`` of the target. When the
    ``with`` block ends the directory is finalised (``summary.json`` written last) and renamed:

    - a *complete* run replaces the target as a whole: one ``renameat2(RENAME_EXCHANGE)``
      where the kernel and file system offer it, else two renames (old target out of the
      way, new one in) with the old result deleted afterwards. Readers see the previous result
      or the new one, never a mixture, and no file of the previous run survives;
    - an *incomplete* run (a solver that did not converge, an integration that diverged) also
      replaces the target, unless the target holds a complete result: then it is kept as
      ``<out>.incomplete-<run_id>`` and the complete result stays;
    - an *interrupted* run (SIGINT, SIGTERM, see :mod:`brachium.interrupts`) never touches
      the target: what was computed is kept as ``<out>.interrupted-<run_id>`` with
      ``summary.json`` saying ``interrupted: true, complete: false``; exit status 130 (SIGINT)
      or 143 (SIGTERM);
    - a run that fails with an exception keeps what it wrote as ``<out>.failed-<run_id>`` (with
      the error in ``summary.json``) and re-raises; if it wrote nothing (bad input found late),
      nothing is left behind;
    - a run killed outright (SIGKILL) leaves its hidden sibling, which names its owner
      (``.owner``: host and pid); the next run into the same target deletes it once that
      process is gone.

``mode="update"`` (incremental, resumable: sweeps, training)
    Files are written straight into the target, each one atomically (a temporary file beside it,
    then ``os.replace``). ``summary.json`` is written at the start (``complete: false,
    in_progress: true``) and rewritten at the end. Reopening a directory of the same command
    resumes it: the run id is kept (every file still carries one id), ``run.resumed`` is True
    and :meth:`RunDirectory.exists` tells which pieces are done. Files of the earlier session
    survive by design; an interrupted session leaves the directory in place, marked
    ``interrupted: true``. A directory of another command is refused.

The target is checked before any work (:func:`check_output_directory`): an existing file, an
unwritable parent (or one where the file system refuses a new directory: ``/proc``, a
read-only mount), an existing non-empty directory that is not a brachium run (no
``summary.json``), or a resumable (``update``) run of another command is refused with
:class:`~brachium.errors.OutputDirectoryError` naming the option, and nothing is created.
"""

from __future__ import annotations

import contextlib
import datetime
import json
import os
import secrets
import shutil
import socket
import sys
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

from brachium import atomic, interrupts, locks, manifest
from brachium.errors import (
    Interrupted,
    OutputDirectoryError,
    ParameterError,
    RunFileError,
    check_choice,
)
from brachium.trajectory import Trajectory

MODES = ("replace", "update")
SUMMARY = "summary.json"
#: file in a staging directory naming its owner (``host pid``), removed before the rename
OWNER = ".owner"
#: summary.json keys written by RunDirectory itself
RESERVED = ("run_id", "command", "argv", "brachium_version", "mode", "started_utc",
            "finished_utc", "interrupted", "signal", "in_progress", "destination", "files",
            "error_exception")


def new_run_id() -> str:
    """A sortable, unique run id: UTC start time and 6 random hex digits."""
    now = datetime.datetime.now(datetime.UTC)
    return f"{now:%Y%m%dT%H%M%S}-{secrets.token_hex(3)}"


def _utc_now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def read_summary(directory: str | Path) -> dict[str, Any] | None:
    """The ``summary.json`` of ``directory`` as a dict, or None if absent or unreadable."""
    try:
        data = json.loads((Path(directory) / SUMMARY).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def holds_complete_result(directory: str | Path) -> bool:
    """Whether ``directory`` holds a finished, complete run (``summary.json`` says so; a
    summary written before run ids existed counts if it has no ``complete: false``)."""
    data = read_summary(directory)
    if data is None:
        return False
    if "complete" in data:
        return data["complete"] is True and not data.get("interrupted", False)
    return data.get("success", True) is not False


def check_output_directory(path: str | Path, *, option: str = "--out", mode: str = "replace",
                           command: str | None = None) -> Path:
    """Check that ``path`` can receive a run directory, creating nothing; return it.

    Raises:
        OutputDirectoryError: ``path`` (or one of its parents) is an existing file; the nearest
            existing parent is not a writable directory, or one in which the file system
            refuses to create a directory (``/proc``, a read-only mount: probed with a hidden
            directory, removed at once); ``path`` is a non-empty directory that is not a
            brachium run, holds a run of another command (``mode="update"``, with ``command``
            given), or holds a resumable run (training, compare, sweep) of another command
            (``mode="replace"``, with ``command`` given: never replaced by, e.g., an
            evaluation). The message starts with ``option``.
    """
    check_choice("run directory mode", mode, MODES)
    text = str(path)
    if not text.strip():
        raise OutputDirectoryError(f"{option} must be a directory path, got {text!r}")
    target = Path(text).expanduser().absolute()
    if target.exists() and not target.is_dir():
        raise OutputDirectoryError(f"{option} {text}: exists and is not a directory")
    ancestor = target.parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise OutputDirectoryError(f"{option} {text}: {ancestor} is a file, not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise OutputDirectoryError(f"{option} {text}: cannot write in {ancestor} "
                                   f"(permission denied); choose another directory")
    if not target.exists():
        _probe(ancestor, option, text)
    if target.is_dir():
        if not os.access(target, os.R_OK | os.W_OK | os.X_OK):
            raise OutputDirectoryError(f"{option} {text}: directory is not writable")
        if any(target.iterdir()):
            summary = read_summary(target)
            if summary is None:
                raise OutputDirectoryError(
                    f"{option} {text}: exists, is not empty and is not a brachium run "
                    f"directory (no readable {SUMMARY}); choose a new or empty directory")
            if mode == "update" and command is not None and summary.get("command") != command:
                raise OutputDirectoryError(
                    f"{option} {text}: holds a {summary.get('command')!r} run, not a "
                    f"{command!r} one; choose another directory")
            if mode == "replace" and command is not None and summary.get("mode") == "update" \
                    and summary.get("command") != command:
                raise OutputDirectoryError(
                    f"{option} {text}: holds a resumable {summary.get('command')!r} run "
                    f"(not a {command!r} result to replace); choose another directory")
    return target


def _probe(ancestor: Path, option: str, text: str) -> None:
    """Create and remove a hidden directory in ``ancestor``: OutputDirectoryError if the file
    system refuses (``/proc``, a read-only mount, a full disk) although the permission bits
    allow it."""
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".brachium-probe-", dir=ancestor))
    except OSError as exc:
        raise OutputDirectoryError(f"{option} {text}: cannot create a directory in {ancestor} "
                                   f"({exc.strerror}); choose another directory") from None


# ------------------------------------------------------------------------------ file writes


def _missing_ancestors(path: Path) -> list[Path]:
    """The ancestors of ``path`` that do not exist yet, deepest first."""
    missing = []
    parent = path.parent
    while not parent.exists():
        missing.append(parent)
        parent = parent.parent
    return missing


def _remove_dead_staging(target: Path) -> None:
    """Delete staging directories of ``target`` left by runs killed on this host (SIGKILL,
    power loss): their owner process no longer exists."""
    host = socket.gethostname()
    for stage in target.parent.glob(f".{target.name}.tmp-*"):
        try:
            owner_host, pid = (stage / OWNER).read_text().split()
        except (OSError, ValueError):
            continue
        if owner_host != host:
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(stage, ignore_errors=True)
        except (PermissionError, ValueError):
            continue


# ------------------------------------------------------------------------------ the run


class RunDirectory:
    """One run's directory; made by :func:`run_directory`, used as a context manager.

    Attributes:
        path: the target directory (``--out``), absolute.
        run_id: the id every file of the run carries.
        command: the command name (``simulate``, ``optimise``, ...).
        argv: the command line, recorded in ``summary.json``.
        mode: ``replace`` or ``update`` (see the module docstring).
        root: where files are written while the run lasts (the hidden sibling in ``replace``
            mode, ``path`` itself in ``update`` mode).
        destination: where the run ended up, set when the ``with`` block ends.
        resumed: ``update`` mode only: an earlier session of the same command was found.
    """

    def __init__(self, path: str | Path, *, command: str, argv: Sequence[str] = (),
                 mode: str = "replace", option: str = "--out", reraise: bool = False) -> None:
        self.mode = check_choice("run directory mode", mode, MODES)
        self.option = option
        self.reraise = reraise
        self.path = check_output_directory(path, option=option, mode=mode, command=command)
        self._lock: locks.Lock | None = None
        self.command = command
        self.argv = tuple(str(a) for a in argv)
        self.run_id = new_run_id()
        self.resumed = False
        self.destination: Path | None = None
        self.root = self.path
        self._summary: dict[str, Any] = {}
        self._entered = False
        self._error: str | None = None
        self._trajectories: list[Path] = []

    # ------------------------------------------------------------------ context

    def __enter__(self) -> RunDirectory:
        with interrupts.shielded():
            self._started = _utc_now()
            self._created = _missing_ancestors(self.path)
            self.path.parent.mkdir(parents=True, exist_ok=True)
            try:
                self._lock = locks.acquire(self.path, command=self.command, option=self.option)
            except BaseException:
                self._remove_created_parents()
                raise
            if self.mode == "update":  # checked again now that no other writer can start
                check_output_directory(self.path, option=self.option, mode=self.mode,
                                       command=self.command)
            if self.mode == "replace":
                _remove_dead_staging(self.path)
                self.root = self.path.parent / f".{self.path.name}.tmp-{self.run_id}"
                self.root.mkdir()
                (self.root / OWNER).write_text(f"{socket.gethostname()} {os.getpid()}\n")
            else:
                previous = read_summary(self.path)
                if previous is not None and previous.get("run_id"):
                    self.run_id = str(previous["run_id"])
                    self.resumed = True
                    self._summary.update({k: v for k, v in previous.items()
                                          if k not in (*RESERVED, "complete")})
                self.path.mkdir(parents=True, exist_ok=True)
                self._write_summary(complete=False, interrupted=False, in_progress=True)
            self._entered = True
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> bool:
        with interrupts.shielded():
            signum = interrupts.received()
            if signum is None and isinstance(exc, KeyboardInterrupt):
                signum = getattr(exc, "signum", 2)
            self._signal = signum
            # an exception after a signal (CasADi may turn one into a RuntimeError) is the
            # interrupt; anything else is a failure and propagates
            failed = exc is not None and signum is None
            if failed:
                self._error = f"{type(exc).__name__}: {exc}"
            try:
                self._finalise(failed)
            finally:
                self._release_lock()
            if signum is not None:
                where = self.destination if self.destination is not None else self.path
                print(f"{self.command}: interrupted; what was computed is kept in {where} "
                      f"(summary.json: interrupted, incomplete)", file=sys.stderr)
                if exc is not None:  # tells the command line the run said where it is kept
                    with contextlib.suppress(AttributeError):
                        exc.run_directory = where  # type: ignore[union-attr]
            elif self.destination is not None and self.destination != self.path:
                print(f"{self.command}: incomplete run kept in {self.destination}; the "
                      f"complete result in {self.path} is untouched", file=sys.stderr)
        # interrupts are handled here (exit_code tells) unless the caller asked for them back;
        # any other exception propagates
        if signum is not None and self.reraise:
            if isinstance(exc, KeyboardInterrupt):
                return False
            error = Interrupted(signum)
            error.run_directory = self.destination or self.path  # type: ignore[attr-defined]
            raise error from exc
        return exc is not None and not failed

    def _finalise(self, failed: bool) -> None:
        interrupted = self._signal is not None
        complete = bool(self._summary.get("complete", False)) and not interrupted and not failed
        if not complete:  # a trajectory saved before the signal arrived is part of this run
            for js in self._trajectories:
                _mark_incomplete(js)
        if self.mode == "update":
            self.destination = self.path
            manifest.write(self.root, self.run_id, skip=(SUMMARY,))
            self._write_summary(complete=complete, interrupted=interrupted, in_progress=False)
            return
        (self.root / OWNER).unlink(missing_ok=True)
        files = [p for p in self.root.rglob("*") if p.is_file()]
        if failed and not files:
            shutil.rmtree(self.root, ignore_errors=True)
            self._release_lock()
            self._remove_created_parents()
            return
        manifest.write(self.root, self.run_id, skip=(SUMMARY,))
        if interrupted:
            destination = self._sibling("interrupted")
        elif failed:
            destination = self._sibling("failed")
        elif complete or not holds_complete_result(self.path):
            destination = self.path
        else:
            destination = self._sibling("incomplete")
        self.destination = destination
        self._write_summary(complete=complete, interrupted=interrupted, in_progress=False)
        if destination == self.path:
            atomic.replace_directory(self.root, self.path)
        else:
            os.rename(self.root, destination)

    def _release_lock(self) -> None:
        if self._lock is not None:
            self._lock.release()
            self._lock = None

    def _remove_created_parents(self) -> None:
        for directory in self._created:  # parents this run created, deepest first
            with contextlib.suppress(OSError):
                directory.rmdir()

    def _sibling(self, label: str) -> Path:
        return self.path.parent / f"{self.path.name}.{label}-{self.run_id}"

    def _write_summary(self, *, complete: bool, interrupted: bool, in_progress: bool) -> None:
        data = dict(self._summary)
        data.update({
            "run_id": self.run_id, "command": self.command, "argv": list(self.argv),
            "brachium_version": atomic.package_version("brachium"), "mode": self.mode,
            "started_utc": self._started,
            "finished_utc": None if in_progress else _utc_now(),
            "complete": complete, "interrupted": interrupted,
            "signal": None if not interrupted else _signal_name(self._signal),
            "in_progress": in_progress,
        })
        if self._error is not None:
            data["error_exception"] = self._error
        if self.destination is not None:
            data["destination"] = str(self.destination)
        data["files"] = sorted(str(p.relative_to(self.root)) for p in self.root.rglob("*")
                               if p.is_file() and not p.name.startswith(".")
                               and p.name not in (SUMMARY, manifest.MANIFEST))
        atomic.write_json(self.root / SUMMARY, data)

    # ------------------------------------------------------------------ status

    @property
    def interrupted(self) -> bool:
        """Whether SIGINT or SIGTERM arrived during the run (so far)."""
        return self.signal is not None

    @property
    def signal(self) -> int | None:
        """The signal that interrupted the run (a KeyboardInterrupt counts as SIGINT), or
        None."""
        return getattr(self, "_signal", None) or interrupts.received()

    @property
    def complete(self) -> bool:
        """The ``complete`` flag set through :meth:`summary` (False until set)."""
        return bool(self._summary.get("complete", False))

    @property
    def exit_code(self) -> int:
        """130/143 if interrupted, else 0 for a complete run and 1 for an incomplete one."""
        if self.signal is not None:
            return interrupts.exit_code(self.signal)
        return 0 if self.complete else 1

    # ------------------------------------------------------------------ writing

    def _check_open(self) -> None:
        if not self._entered or self.destination is not None:
            raise RuntimeError("RunDirectory used outside its `with` block")

    def file(self, name: str) -> Path:
        """The path of ``name`` inside the run (parent directories created), for writers that
        need a path. In ``update`` mode the caller must write it atomically (or use
        :meth:`write_bytes`)."""
        self._check_open()
        relative = Path(name)
        if relative.is_absolute() or ".." in relative.parts or relative.name == SUMMARY:
            raise ParameterError(f"run file name must be relative, inside the run and not "
                                 f"{SUMMARY}, got {name!r}")
        path = self.root / relative
        path.parent.mkdir(parents=True, exist_ok=True)
        return path

    def exists(self, name: str) -> bool:
        """Whether the run already holds ``name`` (for resuming in ``update`` mode)."""
        return (self.root / name).exists()

    def write_bytes(self, name: str, data: bytes) -> Path:
        """Write ``name`` atomically (temporary file, then ``os.replace``); return its path."""
        path = self.file(name)
        with interrupts.deferred():  # a signal lands after the file, not inside it
            atomic.write_file(path, data)
        return path

    def write_text(self, name: str, text: str) -> Path:
        """Write a text file atomically, ending with a ``run_id: <id>`` line."""
        return self.write_bytes(name, f"{text.rstrip()}\n\nrun_id: {self.run_id}\n".encode())

    def write_json(self, name: str, obj: Any) -> Path:
        """Write ``obj`` as JSON atomically (numpy values converted, NaN as null); a mapping
        gets a ``run_id`` key."""
        data = atomic.jsonable(obj)
        if isinstance(data, dict):
            data = {**data, "run_id": self.run_id}
        return self.write_bytes(name, json.dumps(data, indent=2).encode())

    def write_json_atomic(self, name: str, obj: Any) -> Path:
        """The same as :meth:`write_json` (every write is atomic); the name used by
        incremental writers for clarity."""
        return self.write_json(name, obj)

    def save_trajectory(self, traj: Trajectory, name: str = "trajectory") -> tuple[Path, Path]:
        """Save ``traj`` as ``<name>.npz`` + ``<name>.json`` (atomic each, and a signal arriving
        meanwhile is handled after both; the run id is added to its metadata)."""
        from dataclasses import replace

        self._check_open()
        stamped = replace(traj, metadata={**dict(traj.metadata), "run_id": self.run_id},
                          complete=traj.complete and not self.interrupted)
        with interrupts.deferred():  # the .npz and its .json are written as a pair
            paths = stamped.save(self.file(name))
            self._trajectories.append(paths[1])
        return paths

    def save_figure(self, name: str, fig: Any, *, dpi: int = 110) -> Path:
        """Save a matplotlib Figure (:mod:`brachium.plotting`) as ``figures/<name>.png`` (run
        id in the PNG metadata, atomic)."""
        from brachium import plotting

        return self.write_bytes(f"figures/{name}.png",
                                plotting.png_bytes(fig, dpi=dpi, metadata=self.png_metadata))

    @property
    def png_metadata(self) -> dict[str, str]:
        """PNG text chunks for figures written by other helpers (``savefig(metadata=...)``)."""
        return {"Software": "brachium", "Comment": f"run_id: {self.run_id}"}

    def summary(self, **fields: Any) -> dict[str, Any]:
        """Merge ``fields`` into ``summary.json`` (written when the run ends, and already now in
        ``update`` mode); ``complete=True`` marks the run complete. Returns the fields so far."""
        self._check_open()
        bad = set(fields) & set(RESERVED)
        if bad:
            raise ParameterError(f"summary fields {sorted(bad)} are written by RunDirectory")
        self._summary.update(fields)
        if self.mode == "update":
            self._write_summary(complete=False, interrupted=False, in_progress=True)
        return dict(self._summary)


def _mark_incomplete(js: Path) -> None:
    """Set ``complete: false`` in a saved trajectory's ``.json`` (the ``.npz`` is unchanged)."""
    try:
        meta = json.loads(js.read_text())
    except (OSError, ValueError):
        return
    if meta.get("complete") is not False:
        meta["complete"] = False
        atomic.write_file(js, json.dumps(meta, indent=2).encode())


def _signal_name(signum: int | None) -> str | None:
    import signal

    return None if signum is None else signal.Signals(signum).name


def run_directory(path: str | Path, *, command: str, argv: Sequence[str] = (),
                  mode: str = "replace", option: str = "--out", reraise: bool = False
                  ) -> RunDirectory:
    """A :class:`RunDirectory` for ``path`` (checked now, created on ``with``).

    Args:
        path: the target directory (the ``--out`` option).
        command: the command name, recorded in ``summary.json``.
        argv: the command line, recorded in ``summary.json``.
        mode: ``replace`` (write beside, rename over on success) or ``update`` (in place,
            atomic per file, resumable); see the module docstring.
        option: the option name used in error messages.
        reraise: after the run is finalised, raise the interrupt again (the original
            KeyboardInterrupt, or :class:`~brachium.errors.Interrupted` for a signal a solver
            swallowed): library functions that write a run directory use it, so their caller
            sees the Ctrl-C; commands leave it False and return :attr:`RunDirectory.exit_code`.

    Raises:
        OutputDirectoryError: ``path`` cannot be used (see :func:`check_output_directory`).
    """
    return RunDirectory(path, command=command, argv=argv, mode=mode, option=option,
                        reraise=reraise)


def previous_config(out: Path, run: Mapping[str, Any],
                    identity: Callable[[Mapping[str, Any]], dict[str, Any]]
                    ) -> dict[str, Any] | None:
    """The ``config.json`` of the run in ``out`` if it is ``run`` (the same ``identity``:
    for a training run its environment, algorithm, seed and settings); None if ``out`` holds
    none yet (:func:`check_output_directory` has refused anything but an empty directory or a
    run of the command); OutputDirectoryError if it holds another run, RunFileError if its
    config.json cannot be read."""
    config_path = out / "config.json"
    if not config_path.exists():
        return None
    try:
        previous = json.loads(config_path.read_text())
        if not isinstance(previous, dict):
            raise ValueError("not a JSON object")
    except (OSError, ValueError) as exc:
        raise RunFileError(f"{config_path}: damaged ({' '.join(str(exc).split())}); the run "
                           "cannot be resumed: choose another --out") from None
    if identity(previous) != identity(run):
        differ = [k for k, v in identity(run).items() if previous.get(k) != v]
        raise OutputDirectoryError(f"--out {out} holds another run (different "
                                   f"{', '.join(differ)}); choose another directory to start "
                                   "a new one, or repeat its arguments to resume it")
    return previous
