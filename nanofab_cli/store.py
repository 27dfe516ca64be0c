"""The per-tip profile store: the only code that touches profile files.

A tip's memory lives in `<root>/tips/<TIP>/`. Every save writes a complete new *generation* folder
(`gen-<seq>/`: meta.yaml, episodes.json and the files of the agent's kind, for the paper's Q-agent
weights.pt and experience.npz; the tip's calibration is `calibration.yaml` beside them) and then
switches the `CURRENT` pointer to it with one atomic rename, so a process killed at any moment
(SIGKILL included) leaves the previous generation intact and current. The last few generations are
kept: discarding an episode returns to the one before it, byte for byte. A save that fails (a full disk, a read-only
disk, an I/O error) removes what it had written and leaves the previous generation current.

Loading never runs code from a profile: weights load with `weights_only=True`, arrays with
`allow_pickle=False`, metadata with `drivers.yamlfile.load` (safe_load's rules), the episode log with
`json` (profile_format.py: the files' bytes). What each file holds is checked once, as it is read
(profile_schema.py); a file that is not what a profile may hold is refused with a ProfileError
`FILE: FIELD: problem; what to do`, and nothing is written.

The store knows no agent: a profile records its agent's kind (schema 2 names it, schema 1 is the
Q-agent's), and the kind names its files and arrays (agent/kinds.py, interface.ProfileArrays). A
profile of a kind this nanofab does not know is refused in one line, as one of another schema is.

Links. Nothing is written through a symbolic link: the tip's folder, its `lock`, `CURRENT`,
`calibration.yaml`, the run logs (`audit.log`, `calibrate.log`, `runs/`), a generation and a staging
folder are refused if they are links (the message names the link), the lock is opened with
O_NOFOLLOW, every file of a generation is created with O_EXCL and every profile file is read with
O_NOFOLLOW. The profiles root and its `tips/` folder may be links: they are the operator's choice of
where profiles live (`--profiles`), and inside them every file is protected as above.
"""

from __future__ import annotations

import datetime as _dt
import errno
import fcntl
import logging
import os
import re
import shutil
import socket
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from drivers import yamlfile
from nanofab_cli import field_checks, profile_format, profile_schema
from nanofab_cli.agent import kinds
from nanofab_cli.files import NotRegularFileError, read_regular_file, write_atomically, write_durably
from nanofab_cli.profile_format import SchemaVersionError
from nanofab_cli.profile_schema import SchemaError

log = logging.getLogger(__name__)

SCHEMA_VERSION = 1
"""The calibration file's schema (calibration.yaml); a generation's is profile_format.schema_version_for's
(2, which names the agent's kind; schema 1 generations are read as the Q-agent's)."""
KEEP_GENERATIONS = 3
TIP_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}")
"""A tip name, matched whole (fullmatch): see check_tip_name."""
GENERATION_NAME = re.compile(r"gen-[0-9]{1,12}")
PROFILES_ENV = "NANOFAB_PROFILES"
PRETRAINED_ENV = "NANOFAB_PRETRAINED"

_META, _EPISODES = "meta.yaml", "episodes.json"
"""The files of every generation; the agent's kind names the others (its arrays), read between these two."""
_NEVER_LINKS = ("CURRENT", "calibration.yaml", "audit.log", "calibrate.log", "runs")
"""Entries of a tip's folder refused as links. The last three are written by others (the drivers' audit
log, session.run_log, `calibrate`) with a plain open that follows links: the store refuses them when it
takes the lock, before a command opens them."""


class ProfileError(RuntimeError):
    """A profile that cannot be used, read or written; the message names the file and the problem.

    Nothing that was saved before is lost: a refused load writes nothing, a failed save leaves the
    previous generation current."""


class TipInUseError(ProfileError):
    """Another process holds the tip's lock."""


def now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def check_tip_name(tip: str) -> str:
    """`tip` if it is a valid tip name, else ValueError saying what one is.

    A tip name is 1 to 64 characters from the ASCII letters, the digits 0-9, '_', '-' and '.', and
    starts with a letter or a digit. It names a folder (tips/<TIP>/) on every filesystem, so it holds
    no '/', no space and no control character (a trailing newline included: the whole name must
    match), and it is never '.' or '..'. Every command that takes --tip comes through here
    (TipStore.for_tip).
    """
    if not isinstance(tip, str) or not TIP_NAME.fullmatch(tip):
        raise ValueError(
            f"invalid tip name {tip!r}: use 1 to 64 letters, digits, '_', '-' or '.', "
            "starting with a letter or digit"
        )
    return tip


def default_root() -> Path:
    """--profiles, else $NANOFAB_PROFILES, else ./profiles."""
    return Path(os.environ.get(PROFILES_ENV, "profiles"))


def pretrained_path(kind: str = kinds.DEFAULT_KIND) -> Path:
    """The shipped pretrained agent of a kind, found from any working directory: profiles/pretrained/ for the
    paper's P-agent, profiles/pretrained-<kind>/ for another kind's; $NANOFAB_PRETRAINED for either."""
    if os.environ.get(PRETRAINED_ENV):
        return Path(os.environ[PRETRAINED_ENV])
    name = "pretrained" if kind == kinds.DEFAULT_KIND else f"pretrained-{kind}"
    return Path(__file__).resolve().parent.parent / "profiles" / name


@dataclass
class TipMemory:
    """Everything a tip's profile holds, in memory: the agent's state and the tip's records."""

    tip: str
    agent_state: dict[str, Any]
    """The agent's state_dict, as its kind makes and takes it (LiftingAgent.state_dict)."""
    episodes: list[dict[str, Any]] = field(default_factory=list)
    """The episode log: experiment, episode, outcome, steps, final position, times, trajectory."""
    experiments: list[dict[str, Any]] = field(default_factory=list)
    """One record per experiment (molecule): number, state, started, ended, n, confirmation."""
    created: str | None = field(default_factory=now_iso)
    """When the memory was started; None for a pretrained agent (see save_pretrained)."""
    origin: str = "fresh"
    """Where the memory started: 'fresh' (R-agent) or 'pretrained' (P-agent)."""
    agent_kind: str = kinds.DEFAULT_KIND
    """The kind of its agent (agent/kinds.py), which rebuilds it from agent_state and names its files."""

    @property
    def experiment_in_progress(self) -> dict[str, Any] | None:
        if self.experiments and self.experiments[-1]["state"] == "running":
            return self.experiments[-1]
        return None


# -- reading and writing single files ---------------------------------------------------------------


def _link_refused(path: Path) -> ProfileError:
    return ProfileError(f"{path}: is a symbolic link; nanofab never reads or writes a profile through a link: "
                        f"remove the link (rm '{path}') and run again")


def _read(path: Path, remedy: str = "") -> bytes:
    """A profile file's bytes, or ProfileError: missing, a link, not a regular file, unreadable."""
    try:
        return read_regular_file(path)
    except FileNotFoundError:
        raise ProfileError(f"{path}: missing; the profile is incomplete{_then(remedy)}") from None
    except NotRegularFileError:
        raise ProfileError(f"{path}: is not a regular file: remove it{_then(remedy)}") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise _link_refused(path) from None
        raise ProfileError(f"{path}: cannot be read ({exc.strerror or exc.__class__.__name__})") from None


def _then(remedy: str) -> str:
    return f"; {remedy}" if remedy else ""


def _damaged(path: Path, exc: SchemaError, remedy: str) -> ProfileError:
    where = f"{exc.field}: " if exc.field else ""
    return ProfileError(f"{path}: {where}{exc.problem}{_then(remedy)}")


def _advice(exc: OSError) -> str:
    """What the operator can do about a failed write."""
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return "free some space on the disk"
    if exc.errno == errno.EROFS:
        return "the disk is read-only: remount it writable or use another --profiles folder"
    if exc.errno in (errno.EACCES, errno.EPERM):
        return "check the permissions of the profile's folder"
    if exc.errno == errno.EIO:
        return "the disk reported an I/O error: check it"
    return "check the disk and the profile's folder"


def _reason(exc: OSError) -> str:
    name = Path(exc.filename).name if exc.filename else ""
    return f"{name + ': ' if name else ''}{exc.strerror or exc.__class__.__name__}"


def _remove(path: Path) -> None:
    """Remove a generation or staging folder; a link in their place is removed, never what it points to."""
    if path.is_symlink() or path.is_file():
        path.unlink(missing_ok=True)
    else:
        shutil.rmtree(path, ignore_errors=True)


# -- the store -------------------------------------------------------------------------------------


class TipStore:
    """One tip's profile folder: lock, load, save generations, step back."""

    def __init__(self, folder: Path, tip: str):
        self.tip = tip
        self.folder = Path(folder)
        self._lock_fd: int | None = None

    @classmethod
    def for_tip(cls, root: Path, tip: str) -> "TipStore":
        """The store of tip `tip` under the profiles root."""
        return cls(Path(root) / "tips" / check_tip_name(tip), tip)

    def _check_links(self) -> None:
        """Refuse a profile whose folder or one of _NEVER_LINKS is a symbolic link, or whose folder is a file."""
        if self.folder.is_symlink():
            raise ProfileError(
                f"{self.folder}: is a symbolic link; a tip's profile must be a real folder, so that nothing is "
                f"written through a link: remove the link (to keep profiles elsewhere, point --profiles or "
                f"${PROFILES_ENV} there)"
            )
        if self.folder.exists() and not self.folder.is_dir():
            raise ProfileError(f"{self.folder}: is not a folder; move it away to start the tip's profile")
        for name in _NEVER_LINKS:
            if (self.folder / name).is_symlink():
                raise _link_refused(self.folder / name)

    # locking ----------------------------------------------------------------------------------
    def lock(self) -> None:
        """Take the tip's lock for this process (released by the kernel even on SIGKILL).

        The lock file is opened with O_NOFOLLOW and must be a regular file with no other name (a hard
        link), because taking the lock rewrites it with this process's name."""
        self._check_links()
        path = self.folder / "lock"
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise _link_refused(path) from None
            raise ProfileError(f"{self.folder}: cannot be written ({exc.strerror})") from None
        try:
            info = os.fstat(fd)
            if not stat.S_ISREG(info.st_mode) or info.st_nlink != 1:
                raise ProfileError(f"{path}: is not a plain file of this profile (a FIFO, a device or a hard link "
                                   f"to another file); remove it and run again")
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 200, 0).decode("utf-8", "replace").strip() or "another process"
                raise TipInUseError(
                    f"tip {self.tip} is in use ({holder}); wait for that lift to finish or stop it first"
                ) from None
            try:
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()} since {now_iso()}\n".encode(), 0)
            except OSError as exc:
                raise ProfileError(f"{path}: cannot be written ({exc.strerror}); {_advice(exc)}") from None
        except BaseException:
            os.close(fd)
            raise
        self._lock_fd = fd

    def unlock(self) -> None:
        if self._lock_fd is not None:
            fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            os.close(self._lock_fd)
            self._lock_fd = None

    def __enter__(self) -> "TipStore":
        self.lock()
        return self

    def __exit__(self, *exc_info) -> None:
        self.unlock()

    # reading ----------------------------------------------------------------------------------
    def exists(self) -> bool:
        """Has the tip a saved memory? (A CURRENT that is a link counts: loading it says what is wrong.)"""
        return os.path.lexists(self.folder / "CURRENT")

    def generations(self) -> list[Path]:
        """The generation folders, oldest first (anything named gen-<digits>, for numbering the next one)."""
        if not self.folder.is_dir():
            return []
        found = [p for p in self.folder.iterdir() if GENERATION_NAME.fullmatch(p.name)]
        return sorted(found, key=lambda p: int(p.name.split("-")[1]))

    def current_generation(self) -> Path:
        """The generation CURRENT names; ProfileError if it names none (or is a link, or not a file)."""
        pointer = self.folder / "CURRENT"
        saved = [g.name for g in self.generations() if g.is_dir() and not g.is_symlink()]
        remedy = (f"write the name of a saved generation ({', '.join(saved)}) into it" if saved
                  else f"no generation is saved: move {self.folder} away to start the tip afresh")
        raw = _read(pointer, remedy)
        try:
            name = raw.decode("ascii").strip()
        except UnicodeDecodeError:
            name = None
        if name is None or not GENERATION_NAME.fullmatch(name):
            found = raw[:24].decode("ascii", "backslashreplace")
            raise ProfileError(f"{pointer}: does not hold the name of a generation (gen-NNNNNN), "
                               f"found {found!r}; {remedy}")
        generation = self.folder / name
        if generation.is_symlink():
            raise _link_refused(generation)
        if not generation.is_dir():
            raise ProfileError(f"{pointer}: points to {name!r}, which is not a saved generation of this profile; "
                               f"{remedy}")
        return generation

    def _remedy(self, current: Path) -> str:
        """What to do about a damaged current generation: name the earlier one that can be restored."""
        number = int(current.name.split("-")[1])
        earlier = [g for g in self.generations() if int(g.name.split("-")[1]) < number and g.is_dir()]
        back = (f"restore the earlier generation by writing {earlier[-1].name} into {self.folder / 'CURRENT'} "
                f"(nanofab keeps the last {KEEP_GENERATIONS}), or " if earlier else "")
        return f"{back}move {self.folder} away to start the tip afresh"

    def load(self) -> TipMemory:
        """The tip's current memory, every file checked; ProfileError names the file, the field and the remedy."""
        self._check_links()
        current = self.current_generation()
        return load_generation(current, expected_tip=self.tip, remedy=self._remedy(current))

    # calibration: beside the generations, so that replacing the agent's memory keeps it --------
    def load_calibration(self) -> dict[str, Any] | None:
        """The tip's calibration (the fields of detection.Calibration), checked; None if it has none."""
        from nanofab_cli.episode.detection import Calibration  # detection imports nothing of nanofab's

        self._check_links()
        path = self.folder / "calibration.yaml"
        if not os.path.lexists(path):
            return None
        remedy = f"correct it, or measure it again with nanofab calibrate --tip {self.tip}"
        try:
            data = yamlfile.load(_read(path).decode("utf-8"))
        except (UnicodeDecodeError, yaml.YAMLError, RecursionError) as exc:
            raise ProfileError(f"{path}: not readable YAML ({exc.__class__.__name__}); {remedy}") from None
        if not isinstance(data, dict) or data.get("schema_version") != SCHEMA_VERSION \
                or not field_checks.is_int(data["schema_version"]):
            raise ProfileError(f"{path}: not a calibration of schema_version {SCHEMA_VERSION}; {remedy}")
        unknown = sorted(str(k) for k in data if k not in ("schema_version", "tip", "calibration"))
        if unknown:
            raise ProfileError(f"{path}: {unknown[0]}: not a field of a calibration file; {remedy}")
        try:
            Calibration.from_dict(data.get("calibration"))
        except ValueError as exc:
            raise ProfileError(f"{path}: calibration.{exc}; {remedy}") from None
        return data["calibration"]

    def save_calibration(self, calibration: dict[str, Any]) -> Path:
        """Write the calibration atomically (checked as load_calibration checks it); the previous one stays on failure."""
        from nanofab_cli.episode.detection import Calibration

        Calibration.from_dict(calibration)  # never write what would be refused when read
        self._check_links()
        path = self.folder / "calibration.yaml"
        document = {"schema_version": SCHEMA_VERSION, "tip": self.tip, "calibration": calibration}
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            write_atomically(path, profile_format.dump_yaml(document))
        except OSError as exc:
            kept = "the previous calibration is kept" if path.exists() else "no calibration was stored"
            raise ProfileError(f"{path}: not saved ({_reason(exc)}); {kept}: {_advice(exc)} and run again") from None
        return path

    # writing ----------------------------------------------------------------------------------
    def _current_name(self) -> str | None:
        try:
            return self.current_generation().name
        except ProfileError:
            return None

    def _not_saved(self, generation: Path, exc: OSError, previous: str | None) -> ProfileError:
        kept = f"{previous} is still the tip's memory" if previous else "the tip has no saved memory yet"
        return ProfileError(f"{generation}: not saved ({_reason(exc)}); {kept}: {_advice(exc)} and run again")

    def save(self, memory: TipMemory, timestamped: bool = True) -> Path:
        """Write a complete new generation and make it current atomically; `timestamped` False records no
        time of saving (a pretrained agent, whose bytes depend only on what made it).

        Any failure to write (ENOSPC, EDQUOT, EROFS, EIO, permissions) is a ProfileError naming the file
        and the reason; what was written of the new generation is removed and the previous one stays current."""
        # Serialised first: a failure here leaves the disk untouched.
        files = profile_format.encode_generation(memory, saved=now_iso() if timestamped else None)
        self._check_links()
        previous = self._current_name()
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise self._not_saved(self.folder, exc, previous) from None
        existing = self.generations()
        seq = int(existing[-1].name.split("-")[1]) + 1 if existing else 1
        final = self.folder / f"gen-{seq:06d}"
        staging = self.folder / f".staging-{seq:06d}-{os.getpid()}"
        if staging.is_symlink():
            raise _link_refused(staging)
        try:
            if staging.exists():
                shutil.rmtree(staging)  # left by an earlier process that had this pid
            staging.mkdir()
            for name, data in files.items():
                write_durably(staging / name, data)
            _fsync_dir(staging)
            os.rename(staging, final)
        except OSError as exc:
            shutil.rmtree(staging, ignore_errors=True)
            raise self._not_saved(final, exc, previous) from None
        try:
            write_atomically(self.folder / "CURRENT", (final.name + "\n").encode())
        except OSError as exc:
            shutil.rmtree(final, ignore_errors=True)  # CURRENT still names the previous generation
            raise self._not_saved(final, exc, previous) from None
        try:
            _fsync_dir(self.folder)
        except OSError as exc:  # CURRENT names the new generation already: it is saved, perhaps not durably
            log.warning("%s: saved, but the switch to it may not survive a power cut (%s)", final, _reason(exc))
        for old in self.generations()[:-KEEP_GENERATIONS]:
            _remove(old)
        for stale in self.folder.glob(".staging-*"):
            _remove(stale)
        return final

    def step_back(self) -> TipMemory:
        """Make the generation before the current one current again, and return it."""
        self._check_links()
        current = self.current_generation()
        older = [g for g in self.generations() if int(g.name.split("-")[1]) < int(current.name.split("-")[1])]
        if not older:
            raise ProfileError(f"{self.folder}: no earlier generation to return to")
        previous = older[-1]
        if previous.is_symlink():
            raise _link_refused(previous)
        memory = load_generation(previous, expected_tip=self.tip, remedy=f"move {self.folder} away to start the tip afresh")
        try:
            write_atomically(self.folder / "CURRENT", (previous.name + "\n").encode())
        except OSError as exc:
            raise ProfileError(f"{self.folder / 'CURRENT'}: not switched back ({_reason(exc)}); {current.name} is "
                               f"still the tip's memory: {_advice(exc)} and run again") from None
        _remove(current)
        return memory


def load_generation(folder: Path, expected_tip: str | None = None, remedy: str = "") -> TipMemory:
    """Read one generation, every file checked against what it may hold (profile_format, profile_schema).

    meta.yaml is read first: a profile of another schema version, or of a kind of agent this nanofab
    does not know, is not read further; then the kind's files, then the episode log.
    ProfileError says `FILE: FIELD: problem; remedy`; nothing is written."""
    folder = Path(folder)
    if folder.is_symlink():
        raise _link_refused(folder)
    meta = _decode(folder / _META, remedy, profile_format.decode_meta)
    kind = profile_schema.agent_kind(meta)
    specs = kind.arrays().files
    for name in [spec.name for spec in specs] + [_EPISODES]:
        if not os.path.lexists(folder / name):
            raise ProfileError(f"{folder / name}: missing; the profile is incomplete{_then(remedy)}")
    arrays = {}
    for spec in specs:
        arrays[spec.name] = _decode(folder / spec.name, remedy,
                                    lambda raw, spec=spec: profile_format.decode_arrays(spec, raw, kind))
    episodes = _decode(folder / _EPISODES, remedy, lambda raw: profile_format.decode_episodes(raw, kind))
    return TipMemory(
        tip=expected_tip or meta["tip"],
        agent_state=kind.arrays().state(arrays, meta["agent_config"]),
        episodes=episodes,
        experiments=list(meta["experiments"] or []),
        created=meta.get("created") or now_iso(),
        origin=meta.get("origin", "fresh"),
        agent_kind=kind.name,
    )


def _decode(path: Path, remedy: str, decode: Any) -> Any:
    """What one file of a generation holds, decoded and checked; ProfileError naming the file and the field."""
    raw = _read(path, remedy)
    try:
        return decode(raw)
    except SchemaVersionError as exc:  # not damaged: written by another nanofab, so no fresh start is advised
        where = f"{exc.field}: " if exc.field else ""
        raise ProfileError(f"{path}: {where}{exc.problem}") from None
    except SchemaError as exc:
        raise _damaged(path, exc, remedy) from None


def load_pretrained(kind: str = kinds.DEFAULT_KIND) -> TipMemory:
    """The shipped pretrained memory of a kind of agent (the paper's P-agent by default)."""
    memory = _load_pretrained_at(pretrained_path(kind), kind)
    if memory.agent_kind != kind:
        raise ProfileError(f"{pretrained_path(kind)}: the pretrained agent there is of the {memory.agent_kind} kind, "
                           f"not {kind}; point ${PRETRAINED_ENV} at a pretrained {kind} agent, or unset it")
    return memory


def load_pretrained_of_any_kind() -> TipMemory:
    """The pretrained memory at the default pretrained path (the paper's P-agent, or $NANOFAB_PRETRAINED's of any kind)."""
    return _load_pretrained_at(pretrained_path(), kinds.DEFAULT_KIND)


def _load_pretrained_at(folder: Path, kind: str) -> TipMemory:
    store = TipStore(folder, "pretrained")
    if not store.exists():
        raise ProfileError(f"{store.folder}: no pretrained {kind} agent found there (set {PRETRAINED_ENV} or "
                           f"regenerate it)")
    remedy = (f"restore the shipped agent (git checkout -- profiles/{store.folder.name}), or point "
              f"${PRETRAINED_ENV} at one made by nanofab simulate --save-agent")
    return load_generation(store.current_generation(), remedy=remedy)


def save_pretrained(folder: Path, memory: TipMemory) -> None:
    """Write `memory` as the pretrained agent in `folder` (one generation, same layout as a tip).

    A memory without a creation time (`created` None, as `simulate --save-agent` makes it) is written with no
    time of saving either, so that the same command on the same code writes the same bytes.

    The earlier agent there is removed only once the new one is current: a failed save keeps it."""
    store = TipStore(folder, "pretrained")
    saved = store.save(memory, timestamped=memory.created is not None)
    for old in store.generations():
        if old != saved:
            _remove(old)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    try:
        os.fsync(fd)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    finally:
        os.close(fd)
