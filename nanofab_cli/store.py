"""The per-tip profile store: the only code that touches profile files.

A tip's memory lives in `<root>/tips/<TIP>/`. Every save writes a complete new *generation* folder
(`gen-<seq>/`: meta.yaml, weights.pt, experience.npz, episodes.json; the tip's calibration is
`calibration.yaml` beside them) and then switches the `CURRENT`
pointer to it with one atomic rename, so a process killed at any moment (SIGKILL included) leaves
the previous generation intact and current. The last few generations are kept: discarding an
episode returns to the one before it, byte for byte.

Loading never runs code from a profile: weights load with `weights_only=True`, arrays with
`allow_pickle=False`, metadata with `yaml.safe_load`, the episode log with `json`.
"""

from __future__ import annotations

import datetime as _dt
import fcntl
import json
import logging
import os
import re
import shutil
import socket
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from nanofab_cli.files import write_atomically, write_durably

log = logging.getLogger(__name__)

SCHEMA_VERSION = 1
KEEP_GENERATIONS = 3
TIP_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
PROFILES_ENV = "NANOFAB_PROFILES"
PRETRAINED_ENV = "NANOFAB_PRETRAINED"

_FILES = ("meta.yaml", "weights.pt", "experience.npz", "episodes.json")


class ProfileError(RuntimeError):
    """A profile that cannot be used; the message names the file and the problem. Nothing was written."""


class TipInUseError(ProfileError):
    """Another process holds the tip's lock."""


def now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def check_tip_name(tip: str) -> str:
    if not TIP_NAME.match(tip or ""):
        raise ValueError(
            f"invalid tip name {tip!r}: use letters, digits, '_', '-' or '.', starting with a letter or digit"
        )
    return tip


def default_root() -> Path:
    """--profiles, else $NANOFAB_PROFILES, else ./profiles."""
    return Path(os.environ.get(PROFILES_ENV, "profiles"))


def pretrained_path() -> Path:
    """The shipped pretrained agent (the paper's P-agent), found from any working directory."""
    if os.environ.get(PRETRAINED_ENV):
        return Path(os.environ[PRETRAINED_ENV])
    return Path(__file__).resolve().parent.parent / "profiles" / "pretrained"


@dataclass
class TipMemory:
    """Everything a tip's profile holds, in memory: the agent's state and the tip's records."""

    tip: str
    agent_state: dict[str, Any]
    episodes: list[dict[str, Any]] = field(default_factory=list)
    """The episode log: experiment, episode, outcome, steps, final position, times, trajectory."""
    experiments: list[dict[str, Any]] = field(default_factory=list)
    """One record per experiment (molecule): number, state, started, ended, n, confirmation."""
    created: str = field(default_factory=now_iso)
    origin: str = "fresh"
    """Where the memory started: 'fresh' (R-agent) or 'pretrained' (P-agent)."""

    @property
    def experiment_in_progress(self) -> dict[str, Any] | None:
        if self.experiments and self.experiments[-1]["state"] == "running":
            return self.experiments[-1]
        return None


# -- (de)serialising the agent's state -----------------------------------------------------------


def _weights_dict(state: dict[str, Any]) -> dict[str, torch.Tensor]:
    from nanofab_cli.agent import network

    out: dict[str, torch.Tensor] = {}
    for prefix, flat in (("live", state["params"]), ("target", state["target_params"])):
        for name, tensor in network.views(flat).items():
            out[f"{prefix}.{name}"] = tensor.clone()
    for name, tensor in state["adam"].items():
        out[f"adam.{name}"] = tensor.clone()
    out["episodes"] = state["episodes"].clone()
    out["train_steps"] = state["train_steps"].clone()
    out["generator"] = state["generator"].clone()
    return out


def _state_from_weights(weights: dict[str, torch.Tensor], experience: dict[str, np.ndarray], config: dict) -> dict:
    from nanofab_cli.agent import network

    def flat(prefix: str) -> torch.Tensor:
        return torch.cat([weights[f"{prefix}.{name}"].reshape(weights[f"{prefix}.{name}"].shape[0], -1)
                          for name, _ in network.LAYOUT], dim=1)

    return {
        "config": config,
        "params": flat("live"),
        "target_params": flat("target"),
        "adam": {k.split(".", 1)[1]: v for k, v in weights.items() if k.startswith("adam.")},
        "experience": {k: torch.from_numpy(np.array(v)) for k, v in experience.items()},
        "episodes": weights["episodes"],
        "train_steps": weights["train_steps"],
        "generator": weights["generator"],
    }


# -- the store -------------------------------------------------------------------------------------


class TipStore:
    """One tip's profile folder: lock, load, save generations, step back."""

    def __init__(self, folder: Path, tip: str):
        self.tip = tip
        self.folder = Path(folder)
        self._lock_file = None

    @classmethod
    def for_tip(cls, root: Path, tip: str) -> "TipStore":
        """The store of tip `tip` under the profiles root."""
        return cls(Path(root) / "tips" / check_tip_name(tip), tip)

    # locking ----------------------------------------------------------------------------------
    def lock(self) -> None:
        """Take the tip's lock for this process (released by the kernel even on SIGKILL)."""
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            handle = open(self.folder / "lock", "a+")
        except OSError as exc:
            raise ProfileError(f"{self.folder}: cannot be written ({exc.strerror})") from None
        try:
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.seek(0)
            holder = handle.read().strip() or "another process"
            handle.close()
            raise TipInUseError(
                f"tip {self.tip} is in use ({holder}); wait for that lift to finish or stop it first"
            ) from None
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} on {socket.gethostname()} since {now_iso()}\n")
        handle.flush()
        self._lock_file = handle

    def unlock(self) -> None:
        if self._lock_file is not None:
            fcntl.flock(self._lock_file.fileno(), fcntl.LOCK_UN)
            self._lock_file.close()
            self._lock_file = None

    def __enter__(self) -> "TipStore":
        self.lock()
        return self

    def __exit__(self, *exc_info) -> None:
        self.unlock()

    # reading ----------------------------------------------------------------------------------
    def exists(self) -> bool:
        return (self.folder / "CURRENT").exists()

    def generations(self) -> list[Path]:
        return sorted(self.folder.glob("gen-[0-9]*"), key=lambda p: int(p.name.split("-")[1]))

    def current_generation(self) -> Path:
        pointer = self.folder / "CURRENT"
        try:
            name = pointer.read_text().strip()
        except OSError as exc:
            raise ProfileError(f"{pointer}: cannot be read ({exc.strerror})") from None
        if not re.fullmatch(r"gen-[0-9]+", name) or not (self.folder / name).is_dir():
            raise ProfileError(f"{pointer}: points to {name!r}, which is not a saved generation of this profile")
        return self.folder / name

    def load(self) -> TipMemory:
        return load_generation(self.current_generation(), expected_tip=self.tip)

    # calibration: beside the generations, so that replacing the agent's memory keeps it --------
    def load_calibration(self) -> dict[str, Any] | None:
        path = self.folder / "calibration.yaml"
        if not path.exists():
            return None
        try:
            data = yaml.safe_load(path.read_text())
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise ProfileError(f"{path}: not readable ({exc.__class__.__name__})") from None
        if not isinstance(data, dict) or data.get("schema_version") != SCHEMA_VERSION:
            raise ProfileError(f"{path}: not a calibration of schema_version {SCHEMA_VERSION}")
        return data.get("calibration")

    def save_calibration(self, calibration: dict[str, Any]) -> Path:
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / "calibration.yaml"
        text = yaml.safe_dump({"schema_version": SCHEMA_VERSION, "tip": self.tip, "calibration": calibration},
                              sort_keys=False)
        write_atomically(path, text.encode())
        return path

    # writing ----------------------------------------------------------------------------------
    def save(self, memory: TipMemory) -> Path:
        """Write a complete new generation and make it current atomically."""
        self.folder.mkdir(parents=True, exist_ok=True)
        existing = self.generations()
        seq = int(existing[-1].name.split("-")[1]) + 1 if existing else 1
        final = self.folder / f"gen-{seq:06d}"
        staging = self.folder / f".staging-{seq:06d}-{os.getpid()}"
        if staging.exists():
            shutil.rmtree(staging)
        staging.mkdir()
        write_generation(staging, memory)
        _fsync_dir(staging)
        os.rename(staging, final)
        write_atomically(self.folder / "CURRENT", (final.name + "\n").encode())
        _fsync_dir(self.folder)
        for old in self.generations()[:-KEEP_GENERATIONS]:
            shutil.rmtree(old, ignore_errors=True)
        for stale in self.folder.glob(".staging-*"):
            shutil.rmtree(stale, ignore_errors=True)
        return final

    def step_back(self) -> TipMemory:
        """Make the generation before the current one current again, and return it."""
        current = self.current_generation()
        older = [g for g in self.generations() if int(g.name.split("-")[1]) < int(current.name.split("-")[1])]
        if not older:
            raise ProfileError(f"{self.folder}: no earlier generation to return to")
        previous = older[-1]
        memory = load_generation(previous, expected_tip=self.tip)
        write_atomically(self.folder / "CURRENT", (previous.name + "\n").encode())
        shutil.rmtree(current, ignore_errors=True)
        return memory


def write_generation(folder: Path, memory: TipMemory) -> None:
    """The four files of one generation."""
    state = memory.agent_state
    experience = {k: v.numpy() for k, v in state["experience"].items()}
    meta = {
        "schema_version": SCHEMA_VERSION,
        "tip": memory.tip,
        "created": memory.created,
        "saved": now_iso(),
        "origin": memory.origin,
        "agent_config": dict(state["config"]),
        "experiments": memory.experiments,
        "episodes_in_memory": int(state["episodes"].max()) if state["episodes"].numel() else 0,
    }
    write_durably(folder / "meta.yaml", yaml.safe_dump(meta, sort_keys=False).encode())
    with open(folder / "weights.pt", "wb") as f:
        torch.save(_weights_dict(state), f)
        f.flush()
        os.fsync(f.fileno())
    with open(folder / "experience.npz", "wb") as f:
        ruptures, successes = _terminal_positions(experience)
        np.savez(f, **experience, rupture_positions_angstrom=ruptures, success_positions_angstrom=successes)
        f.flush()
        os.fsync(f.fileno())
    write_durably(folder / "episodes.json", json.dumps(memory.episodes).encode())


def _terminal_positions(experience: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """This tip's rupture and success positions (Å) of run 0, for a reader of the profile (the agent derives
    its own); those inherited from a pretrained memory are not this tip's and are left out."""
    from nanofab_cli.agent import lattice

    data, size = experience["data"], experience["size"]
    if data.shape[0] == 0 or data.shape[1] == 0:
        return np.zeros((0, 3)), np.zeros((0, 3))
    inherited = int(experience["inherited"][0]) if "inherited" in experience else 0
    rows = data[0, inherited : int(size[0])]
    terminal = rows[:, 8] > 0
    s2 = rows[:, 5:8] * np.asarray(lattice.STEP_ANGSTROM)
    return s2[terminal & (rows[:, 4] < 0)], s2[terminal & (rows[:, 4] > 0)]


def load_generation(folder: Path, expected_tip: str | None = None) -> TipMemory:
    """Read one generation, checking every file; ProfileError names the file and the problem."""
    for name in _FILES:
        if not (folder / name).is_file():
            raise ProfileError(f"{folder / name}: missing; the profile is incomplete")
    meta_path = folder / "meta.yaml"
    try:
        meta = yaml.safe_load(meta_path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ProfileError(f"{meta_path}: not readable metadata ({exc.__class__.__name__})") from None
    if not isinstance(meta, dict) or "schema_version" not in meta:
        raise ProfileError(f"{meta_path}: no schema_version; not a nanofab profile")
    if meta["schema_version"] != SCHEMA_VERSION:
        raise ProfileError(
            f"{meta_path}: schema_version {meta['schema_version']!r} is not the one this nanofab reads "
            f"({SCHEMA_VERSION}); use a matching nanofab version"
        )
    for key in ("tip", "agent_config", "experiments"):
        if key not in meta:
            raise ProfileError(f"{meta_path}: field {key!r} is missing")
    try:
        weights = torch.load(folder / "weights.pt", weights_only=True)
    except Exception as exc:  # torch raises many types for a damaged file
        raise ProfileError(f"{folder / 'weights.pt'}: damaged ({exc.__class__.__name__}: {str(exc)[:80]})") from None
    try:
        with np.load(folder / "experience.npz", allow_pickle=False) as npz:
            experience = {k: npz[k] for k in ("data", "priority", "size", "max_priority", "inherited") if k in npz}
    except Exception as exc:
        raise ProfileError(f"{folder / 'experience.npz'}: damaged ({exc.__class__.__name__})") from None
    try:
        episodes = json.loads((folder / "episodes.json").read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ProfileError(f"{folder / 'episodes.json'}: damaged ({exc.__class__.__name__})") from None
    try:
        state = _state_from_weights(weights, experience, meta["agent_config"])
    except (KeyError, RuntimeError, ValueError) as exc:
        raise ProfileError(f"{folder / 'weights.pt'}: not the weights of this agent ({exc})") from None
    return TipMemory(
        tip=expected_tip or meta["tip"],
        agent_state=state,
        episodes=episodes,
        experiments=list(meta["experiments"] or []),
        created=meta.get("created", now_iso()),
        origin=meta.get("origin", "fresh"),
    )


def load_pretrained() -> TipMemory:
    """The shipped P-agent's memory."""
    store = TipStore(pretrained_path(), "pretrained")
    if not store.exists():
        raise ProfileError(f"{store.folder}: no pretrained agent found there (set {PRETRAINED_ENV} or regenerate it)")
    return load_generation(store.current_generation())


def save_pretrained(folder: Path, memory: TipMemory) -> None:
    """Write `memory` as the pretrained agent in `folder` (one generation, same layout as a tip)."""
    store = TipStore(folder, "pretrained")
    for old in store.generations():
        shutil.rmtree(old)
    store.save(memory)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
