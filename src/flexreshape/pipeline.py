"""The design cycle of the paper as stages with artifacts on disk, and the
content-addressed cache that decides what is current in a run directory.

A stage runs with a :class:`Context`. It reads the run directory through ``ctx.input`` (the
file's sha256 is recorded, and a file that no valid stage record vouches for is refused) and
files outside it through ``ctx.input_file``; every key it reads from ``ctx.config`` is recorded
with its value; it writes through ``ctx.path`` / ``ctx.write_dir`` / ``ctx.output_dir``, which
point into a staging directory ``.stages/<stage>.partial``. When the stage returns, the runner
moves its files into the run directory (``os.replace``, one file at a time), hashes them and
writes the stage record ``.stages/<stage>.json`` last, atomically, with a checksum of its own.

A record is reused only when it is intact, was made by the same package source, read the same
settings and the same upstream results, and every input and output file still has the recorded
hash; anything else makes the stage rerun (a damaged record included: it is a stage to rerun,
never a crash). ``summary.json`` and ``report.html`` are built from the valid records only: a
failed, killed, skipped or stale stage is listed with its reason, and its old numbers are not
shown. ``.stages/_manifest.json`` holds the settings the directory was last run with; a run with
other settings makes them current, so every result made with the old ones is stale (shown as such,
recomputed as the run gets to it) -- nothing from the old settings is ever presented as current.

What a stage says goes to ``ctx.log`` (by default the ``flexreshape`` logger at INFO); how far it
is goes to ``ctx.progress(done, total, label)``, which the command line shows as a percentage with
the time left. ``summary.json`` says whether the run was quick (``"mode"``).

Durability: every write is atomic, so a killed process leaves old or new files, never torn ones,
and the record is written after the outputs it vouches for. Nothing is fsynced: after a power loss
a record may survive its outputs, which the hashes then catch (the stage reruns).
"""

from __future__ import annotations

import contextlib
import datetime
import hashlib
import json
import logging
import os
import re
import shutil
import time
import traceback
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__, atomic
from .code_digest import function_digest, package_digest
from .errors import RunDirectoryError, StageMissing, UnverifiedInput
from .parallel import keep_pool

FORMAT = 2  # of the stage records and the manifest (format 1: no content hashes)
STATE_DIR = ".stages"
MANIFEST = "_manifest.json"
VALID = ("done", "cached")
# rewritten by every command from the records; never a stage's input or output
DERIVED = ("summary.json", "report.html")
_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")

#: The stages' progress lines (``ctx.log``) go to this logger at INFO; the command line shows INFO
#: (``--quiet``: WARNING, ``--verbose``: DEBUG, with the cache's decisions).
logger = logging.getLogger("flexreshape")


def _info(msg: str) -> None:
    logger.info(msg)


@dataclass
class Stage:
    """One step of the cycle.

    ``inputs`` must have a valid result for the stage to run (in ``reproduce``); ``optional``
    inputs are used when they have one. The digests of both enter the stage's record, so a
    stage whose upstream result changed (or disappeared) reruns.
    """

    name: str
    run: Callable[[Context], dict]
    inputs: tuple[str, ...] = ()
    issue: int | None = None
    description: str = ""
    optional: tuple[str, ...] = ()


@dataclass
class StageState:
    """What the run directory holds for one stage.

    ``status``: ``done`` (computed by this command), ``cached`` (a valid record), ``failed``,
    ``missing`` (not implemented, or never ran), ``skipped`` (an input stage has no valid
    result), ``stale`` (a record that no longer matches its inputs, outputs, settings or code,
    or a damaged one), ``killed`` (its run was interrupted) or ``running``. ``record`` is the
    parsed record when there is one (for a stale one too); only a valid state's results count.
    """

    status: str
    reason: str | None = None
    record: dict | None = None

    @property
    def valid(self) -> bool:
        return self.status in VALID and self.record is not None

    @property
    def digest(self) -> str | None:
        return self.record["digest"] if self.valid else None


# ----------------------------------------------------------------------------- hashing

_HASH_MEMO: dict | None = None


@contextlib.contextmanager
def _hash_scope():
    """Within one command, a file whose (inode, size, mtime) did not change is not hashed twice."""
    global _HASH_MEMO
    outer, _HASH_MEMO = _HASH_MEMO, {} if _HASH_MEMO is None else _HASH_MEMO
    try:
        yield
    finally:
        _HASH_MEMO = outer


def _stat_key(p: Path):
    st = os.stat(p)
    return (str(p), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns)


def sha256_file(path) -> str:
    """The sha256 (hex) of a file's content."""
    p = Path(path)
    key = _stat_key(p) if _HASH_MEMO is not None else None
    if key is not None and key in _HASH_MEMO:
        return _HASH_MEMO[key]
    h = hashlib.sha256()
    with open(p, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    digest = h.hexdigest()
    if key is not None:
        _HASH_MEMO[key] = digest
    return digest


def _hash_or_none(p: Path) -> str | None:
    try:
        return sha256_file(p) if p.is_file() else None
    except OSError:
        return None


def _canon(obj) -> str:
    return json.dumps(_jsonable(obj), sort_keys=True, separators=(",", ":"), default=str)


def _digest(obj) -> str:
    return hashlib.sha256(_canon(obj).encode()).hexdigest()


def _jsonable(x):
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        x = x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None  # strict JSON has no NaN/Inf: a value that was not computed is null
    if isinstance(x, Path):
        return str(x)
    return x


def code_digest() -> str:
    """Hash of the whole package source (the digest of a stage no stage list describes)."""
    return package_digest()


def stage_codes(stages) -> dict:
    """``{stage name: digest of the source its function can reach}``
    (:func:`flexreshape.code_digest.function_digest`): a record is reused only while that source
    is unchanged, so an edit of the design layer keeps the twin's and the identification's."""
    return {st.name: function_digest(st.run) for st in stages}


def one_line(exc: BaseException) -> str:
    """An exception as one line: the file and the problem for OS errors, else type and message."""
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        msg = f"{exc.filename}: {exc.strerror}"
    else:
        msg = str(exc) or type(exc).__name__
        if not isinstance(exc, (ValueError, StageMissing, UnverifiedInput, RunDirectoryError)):
            msg = f"{type(exc).__name__}: {msg}"
    msg = " ".join(msg.split())
    return msg if len(msg) <= 400 else msg[:397] + "..."


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M:%S UTC")


def _show(v) -> str:
    s = json.dumps(_jsonable(v), default=str)
    return s if len(s) <= 60 else s[:57] + "..."


def _rel(out: Path, p: Path) -> str:
    return Path(os.path.relpath(p, out)).as_posix()


PACKAGE_PREFIX = "package:"


def _package_root() -> Path:
    return Path(__file__).resolve().parent


def _input_key(root: Path, p: Path) -> str:
    """How a record names an input file: relative inside the run directory, ``package:REL`` for a
    file of the installed flexreshape package (a packaged recipe or structure file; resolved
    against the package that checks the record, so that another checkout or installation compares
    its own copy), else the absolute path."""
    pkg = _package_root()
    if p.is_relative_to(root):
        return _rel(root, p)
    if p.is_relative_to(pkg):
        return PACKAGE_PREFIX + _rel(pkg, p)
    return str(p)


def _input_path(out: Path, key: str) -> Path:
    """The file a record's input key names (the inverse of :func:`_input_key`)."""
    if key.startswith(PACKAGE_PREFIX):
        return _package_root() / key[len(PACKAGE_PREFIX):]
    return Path(key) if key.startswith("/") else out / key


def _valid_input_key(key) -> bool:
    if not isinstance(key, str):
        return False
    if key.startswith(PACKAGE_PREFIX):
        return _safe_rel(key[len(PACKAGE_PREFIX):])
    return key.startswith("/") or _safe_rel(key)


def _safe_rel(rel) -> bool:
    """A path a record may name inside the run directory (no escape, not the state directory)."""
    if not isinstance(rel, str) or not rel or rel.startswith("/") or "\\" in rel:
        return False
    parts = rel.split("/")
    return ".." not in parts and "" not in parts and "." not in parts and parts[0] != STATE_DIR


# ----------------------------------------------------------------------------- the context


class _TrackedConfig(Mapping):
    """A read-only view of the settings that records every key a stage reads (and the absent
    keys it asked for)."""

    def __init__(self, base: Mapping, run: _StageRun):
        self._base, self._run = base, run

    def __getitem__(self, key):
        if key in self._base:
            self._run.config_read[key] = _jsonable(self._base[key])
            return self._base[key]
        self._run.config_absent.add(key)
        raise KeyError(key)

    def __contains__(self, key):
        try:
            self[key]
        except KeyError:
            return False
        return True

    def _all(self):
        for k in self._base:
            self._run.config_read[k] = _jsonable(self._base[k])

    def __iter__(self):
        self._all()
        return iter(self._base)

    def __len__(self):
        self._all()
        return len(self._base)


@dataclass
class _StageRun:
    name: str
    staging: Path
    trusted: dict  # rel -> (sha256, stage) of the outputs of valid records
    claimed: dict  # rel -> stage, from every record read (for messages)
    states: dict
    inputs: dict = field(default_factory=dict)
    config_read: dict = field(default_factory=dict)
    config_absent: set = field(default_factory=set)
    replace_dirs: set = field(default_factory=set)


@dataclass
class Context:
    """What a stage sees: the run directory, its settings, the results of the valid stages.

    Outside a stage run (a plain ``Context`` on a run directory, as the benchmarks use) ``input``
    returns paths without checks and ``path`` writes into the run directory itself.
    """

    out: Path
    config: dict
    force: bool = False
    log: Callable[[str], None] = field(default=_info)
    results: dict = field(default_factory=dict)
    cache: dict = field(default_factory=dict)  # in-process objects shared by stages (not saved)
    debug: bool = False
    states: dict = field(default_factory=dict)  # stage -> StageState
    order: list = field(default_factory=list)  # the stages of this run directory, in order
    stage_configs: dict | None = None  # each stage's settings (the manifest); default: config
    codes: dict = field(default_factory=dict)  # stage -> digest of the source it runs
    # (stage, done, total, label) -> None: how the command line shows ``progress`` (a bar)
    on_progress: Callable[[str, int, int, str], None] | None = None
    _run: _StageRun | None = field(default=None, repr=False)

    def __post_init__(self):
        self.out = Path(self.out)

    def progress(self, done: int, total: int, label: str = "") -> None:
        """Report that ``done`` of ``total`` steps of the running stage have finished; ``label``
        says what is counted (e.g. ``"open-loop experiments"``). Call it with ``done = 0`` when
        the steps start, so that the time left is estimated from their start. The command line
        shows it as a percentage with the time left (``on_progress``); otherwise it is a debug
        line of the log."""
        stage = self._run.name if self._run is not None else ""
        if self.on_progress is not None:
            self.on_progress(stage, int(done), int(total), label)
        else:
            logger.debug(f"    {stage}: {label} {done}/{total}")

    @property
    def write_dir(self) -> Path:
        """Where the running stage writes: its staging directory (the run directory otherwise)."""
        return self._run.staging if self._run is not None else self.out

    def path(self, *parts) -> Path:
        """A file the stage writes (its parent directory is created)."""
        p = self.write_dir.joinpath(*parts)
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    def output_dir(self, *parts) -> Path:
        """A directory the stage writes whole: files under it in the run directory that this run
        of the stage did not write are removed when its outputs are moved in."""
        p = self.write_dir.joinpath(*parts)
        if p.exists():
            shutil.rmtree(p)
        p.mkdir(parents=True)
        if self._run is not None:
            self._run.replace_dirs.add(Path(*parts).as_posix())
        return p

    def input(self, *parts, optional: bool = False) -> Path | None:
        """A file of the run directory that the stage reads, verified and recorded.

        The file must be an output of a valid stage record, with the hash recorded there;
        otherwise :class:`UnverifiedInput`. With ``optional``, an absent file gives None (and
        its absence is recorded, so the stage reruns when it appears).
        """
        p = self.out.joinpath(*parts)
        run = self._run
        if run is None:
            return None if optional and not p.exists() else p
        rel = _rel(self.out, p)
        if not p.is_file():
            if optional:
                run.inputs[rel] = None
                return None
            raise UnverifiedInput(f"{p} is missing{self._owner_note(rel)}")
        h = sha256_file(p)
        ok = run.trusted.get(rel)
        if ok is None:
            raise UnverifiedInput(f"{p} is not verified: {self._owner_note(rel, bare=True)}")
        if ok[0] != h:
            raise UnverifiedInput(f"{p} was altered after stage {ok[1]} wrote it")
        run.inputs[rel] = h
        return p

    def _owner_note(self, rel: str, bare: bool = False) -> str:
        run = self._run
        owner = run.claimed.get(rel) if run is not None else None
        if owner is None:
            note = "no stage record of this directory wrote it"
        else:
            st = run.states.get(owner)
            why = f"{st.status}" + (f": {st.reason}" if st is not None and st.reason else "") if st else "unknown"
            note = f"stage {owner}, which writes it, is {why}"
        return note if bare else f" ({note})"

    def input_file(self, path) -> Path:
        """A file the user named (a recording) that the stage reads: its hash is recorded, so the
        stage reruns when the file changes. It is the user's input, not a stage's output, so it
        is not checked against the records (it may even lie inside the run directory)."""
        p = Path(path).resolve()
        if self._run is not None:
            root = self.out.resolve()
            key = _input_key(root, p)
            if not _valid_input_key(key):
                raise UnverifiedInput(f"{p}: a stage's input cannot lie in {root / STATE_DIR}")
            self._run.inputs[key] = _hash_or_none(p)
        return p


# ----------------------------------------------------------------------------- records


def _record_path(out: Path, name: str) -> Path:
    return Path(out) / STATE_DIR / f"{name}.json"


def _marker_path(out: Path, name: str) -> Path:
    return Path(out) / STATE_DIR / f"{name}.running"


def _checksum(doc: dict) -> str:
    return _digest({k: v for k, v in doc.items() if k != "checksum"})


def _write_checked(path: Path, doc: dict) -> None:
    doc = _jsonable(doc)
    doc["checksum"] = _checksum(doc)
    atomic.write_json(path, doc, fsync=False)  # see "Durability" in the module docstring


def _is_hash(v, none_ok=False) -> bool:
    return (v is None and none_ok) or (isinstance(v, str) and re.fullmatch(r"[0-9a-f]{64}", v) is not None)


def _field_problem(rec: dict, name: str) -> str | None:
    if rec.get("stage") != name:
        return f"it names stage {rec.get('stage')!r}"
    status = rec.get("status")
    if status not in ("done", "failed", "missing"):
        return f"unknown status {status!r}"
    if not isinstance(rec.get("orphans", []), list) or not all(_safe_rel(r) for r in rec.get("orphans", [])):
        return "bad orphans list"
    if status != "done":
        return None if isinstance(rec.get("error"), str) else "no error message"
    for key, kind in (("config", dict), ("config_absent", list), ("upstream", dict), ("inputs", dict),
                      ("outputs", dict), ("result", dict), ("code", str), ("digest", str)):
        if not isinstance(rec.get(key), kind):
            return f"field {key!r} missing or of the wrong type"
    if not all(_is_hash(v, none_ok=True) for v in rec["upstream"].values()):
        return "bad upstream digest"
    for path, h in rec["inputs"].items():
        if not _is_hash(h, none_ok=True) or not _valid_input_key(path):
            return f"bad input entry {path!r}"
    for rel, h in rec["outputs"].items():
        if not _is_hash(h) or not _safe_rel(rel):
            return f"bad output entry {rel!r}"
    return None


def read_record(out, name: str) -> tuple[dict | None, str | None]:
    """The stage's record and None, or None and what is wrong with it (None, None: no record)."""
    p = _record_path(out, name)
    rel = f"{STATE_DIR}/{name}.json"
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None, None
    except (OSError, UnicodeDecodeError) as exc:
        return None, f"its record {rel} cannot be read ({one_line(exc)})"
    try:
        rec = json.loads(text)
    except ValueError as exc:
        return None, f"its record {rel} is damaged (not valid JSON: {getattr(exc, 'msg', exc)})"
    if not isinstance(rec, dict):
        return None, f"its record {rel} is damaged (not a JSON object)"
    if rec.get("format") != FORMAT:
        return None, (f"its record {rel} was written by an older flexreshape "
                      f"(format {rec.get('format', 1)}, without content hashes)")
    if rec.get("checksum") != _checksum(rec):
        return None, f"its record {rel} was altered or damaged (checksum mismatch)"
    problem = _field_problem(rec, name)
    if problem:
        return None, f"its record {rel} is damaged ({problem})"
    return rec, None


def _read_marker(out: Path, name: str) -> dict | None:
    p = _marker_path(out, name)
    if not p.exists():
        return None
    try:
        m = json.loads(p.read_text())
        return m if isinstance(m, dict) else {}
    except (OSError, ValueError):
        return {}  # a marker cut short by a kill still says the stage was running


def _pid_alive(pid) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _stale_reason(out: Path, rec: dict, config, code: str, upstream: dict) -> str | None:
    """Why a ``done`` record is not valid now (None: it is)."""
    if config is None:
        return "it is not part of this run directory's settings"
    if rec["code"] != code:
        return "it was computed by other code (the source it runs changed since)"
    for k, v in rec["config"].items():
        if k not in config:
            return f"setting {k!r} is no longer given (was {_show(v)})"
        if _canon(config[k]) != _canon(v):
            return f"setting {k!r} changed ({_show(v)} -> {_show(config[k])})"
    for k in rec["config_absent"]:
        if k in config:
            return f"setting {k!r} is given now ({_show(config[k])})"
    for n in sorted(set(rec["upstream"]) | set(upstream)):
        was, now = rec["upstream"].get(n), upstream.get(n)
        if was != now:
            if now is None:
                return f"its input stage {n} has no valid result now"
            return f"its input stage {n} has a result now" if was is None else f"its input stage {n} changed"
    for path, h in rec["inputs"].items():
        cur = _hash_or_none(_input_path(out, path))
        if cur != h:
            what = "is missing" if cur is None else ("appeared" if h is None else "changed")
            return f"input {path} {what} since it ran"
    for rel, h in rec["outputs"].items():
        p = out / rel
        if not p.is_file():
            return f"output {rel} is missing"
        if _hash_or_none(p) != h:
            return f"output {rel} was altered since it was written"
    return None


def evaluate(out, names, configs: dict, code, states: dict | None = None, *,
             locked: bool = True) -> dict:
    """The state of each stage in ``names`` (and of the stages their records depend on), judged
    from the run directory alone; ``states`` already known are kept.

    ``locked``: the caller holds the directory's lock, so a running-marker of another process
    is a killed run; otherwise its process id decides between running and killed. ``code`` is
    the digest of the source each stage runs (one string for all, or ``{stage: digest}``; a stage
    not in the mapping is judged against the whole package's digest).
    """
    out = Path(out)
    states = {} if states is None else states
    visiting: set = set()

    def ev(name: str) -> StageState:
        if name in states:
            return states[name]
        if name in visiting or not _NAME.match(name):
            return StageState("stale", "its record has cyclic or invalid stage inputs")
        visiting.add(name)
        rec, problem = read_record(out, name)
        if rec is not None and rec["status"] == "done":
            upstream = {n: ev(n).digest for n in rec["upstream"]}
            own = code if isinstance(code, str) else code.get(name) or code_digest()
            reason = _stale_reason(out, rec, configs.get(name), own, upstream)
            st = StageState("cached", None, rec) if reason is None else StageState("stale", reason, rec)
        elif rec is not None:
            st = StageState(rec["status"], rec.get("error"), rec)
        elif problem:
            st = StageState("stale", problem)
        else:
            st = StageState("missing", "it never ran in this directory")
        marker = _read_marker(out, name)
        if marker is not None and not st.valid:
            started = marker.get("started", "at an unknown time")
            pid = marker.get("pid")
            if pid == os.getpid() or (not locked and _pid_alive(pid)):
                st = StageState("running", f"running since {started} (pid {marker.get('pid')})", st.record)
            else:
                st = StageState("killed", f"its run was killed or interrupted (started {started}); no result",
                                st.record)
        visiting.discard(name)
        states[name] = st
        return st

    for n in names:
        ev(n)
    return states


def _trusted(states: dict) -> tuple[dict, dict]:
    trusted, claimed = {}, {}
    for name, st in states.items():
        if st.record is not None:
            for rel in st.record.get("outputs", {}) if st.record.get("status") == "done" else ():
                claimed.setdefault(rel, name)
        if st.valid:
            for rel, h in st.record["outputs"].items():
                trusted[rel] = (h, name)
                claimed[rel] = name
    return trusted, claimed


# ----------------------------------------------------------------------------- running


def _snapshot(out: Path) -> dict:
    """(mtime, size, inode) of every file of the run directory outside the state directory."""
    snap = {}
    for dirpath, dirnames, filenames in os.walk(out):
        rel_dir = _rel(out, Path(dirpath))
        if rel_dir == ".":
            dirnames[:] = [d for d in dirnames if d != STATE_DIR]
        for f in filenames:
            rel = f if rel_dir == "." else f"{rel_dir}/{f}"
            if rel in DERIVED:
                continue
            try:
                st = os.stat(Path(dirpath, f))
            except FileNotFoundError:
                continue
            snap[rel] = (st.st_mtime_ns, st.st_size, st.st_ino)
    return snap


def _files_under(root: Path) -> list[str]:
    out = []
    for dirpath, _, filenames in os.walk(root):
        for f in filenames:
            out.append(_rel(root, Path(dirpath, f)))
    return sorted(out)


def _execute(st: Stage, ctx: Context, code: str, upstream: dict, old: dict | None) -> StageState:
    """Run one stage into its staging directory and, if it succeeds, commit its outputs."""
    out, sd = ctx.out, ctx.out / STATE_DIR
    staging = sd / f"{st.name}.partial"
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    marker = _marker_path(out, st.name)
    atomic.write_json(marker, {"pid": os.getpid(), "started": _now()}, fsync=False)
    trusted, claimed = _trusted(ctx.states)
    run = _StageRun(st.name, staging, trusted, claimed, ctx.states)
    # files the earlier runs of this stage wrote and no later record lists
    orphans = set()
    if old is not None:
        orphans |= set(old.get("orphans", [])) | (set(old["outputs"]) if old["status"] == "done" else set())
    before = _snapshot(out)
    base = ctx.config
    ctx.config, ctx._run = _TrackedConfig(base, run), run
    t0 = time.perf_counter()
    error = None
    try:
        result = _jsonable(dict(st.run(ctx)))
    except StageMissing as exc:
        error = ("missing", one_line(exc), None)
    except Exception as exc:  # a failing stage must not hide what the others computed
        error = ("failed", one_line(exc), traceback.format_exc())
    finally:
        ctx.config, ctx._run = base, None
    elapsed = time.perf_counter() - t0
    if error is None:
        stray = sorted(set(before.items()) ^ set(_snapshot(out).items()))
        if stray:
            names = sorted({r for r, _ in stray})
            error = ("failed", f"it changed {names[0]}" + (f" and {len(names) - 1} more file(s)" if len(names) > 1 else "")
                     + " outside its staging directory (stage code must write through ctx.path)", None)
    common = {"format": FORMAT, "stage": st.name, "finished": _now(), "runtime_s": elapsed}
    files = _files_under(staging) if error is None else []
    if any(rel in DERIVED for rel in files):
        error = ("failed", f"it wrote {', '.join(r for r in files if r in DERIVED)}, which the pipeline "
                 "writes", None)
    if error is not None:
        # the old record goes (its outputs are no longer vouched for); its files are remembered
        # so that the next successful run removes what it does not write again
        status, msg, tb = error
        _write_checked(_record_path(out, st.name),
                       {**common, "status": status, "error": msg, "traceback": tb, "orphans": sorted(orphans)})
        with contextlib.suppress(FileNotFoundError):
            marker.unlink()
        shutil.rmtree(staging, ignore_errors=True)
        return StageState(status, msg)
    outputs = {rel: sha256_file(staging / rel) for rel in files}
    # the previous run's files that this run did not write go, unless a valid record of
    # another stage vouches for them
    leftovers = set(orphans)
    for d in run.replace_dirs:
        if (out / d).is_dir():
            leftovers |= {f"{d}/{r}" for r in _files_under(out / d)}
    for rel in sorted(leftovers - set(outputs)):
        if _safe_rel(rel) and rel not in DERIVED and trusted.get(rel, (None, st.name))[1] == st.name:
            with contextlib.suppress(FileNotFoundError, IsADirectoryError):
                (out / rel).unlink()
    for rel in files:
        dest = out / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        os.replace(staging / rel, dest)
    result = _unstage(result, str(staging) + os.sep)
    rec = {**common, "status": "done", "code": code, "config": dict(run.config_read),
           "config_absent": sorted(run.config_absent - set(run.config_read)),
           "upstream": upstream, "inputs": run.inputs, "outputs": outputs, "result": result,
           "digest": _digest({"outputs": outputs, "result": result})}
    _write_checked(_record_path(out, st.name), rec)  # the record last
    with contextlib.suppress(FileNotFoundError):
        marker.unlink()
    shutil.rmtree(staging, ignore_errors=True)
    rec, _ = read_record(out, st.name)
    return StageState("done", None, rec)


def _unstage(x, prefix: str):
    """Paths into the staging directory (figure lists of the stage results) as run-directory paths."""
    if isinstance(x, dict):
        return {k: _unstage(v, prefix) for k, v in x.items()}
    if isinstance(x, list):
        return [_unstage(v, prefix) for v in x]
    if isinstance(x, str) and x.startswith(prefix):
        return x[len(prefix):].replace(os.sep, "/")
    return x


def _sync_results(ctx: Context) -> None:
    ctx.results.clear()
    ctx.results.update({n: s.record["result"] for n, s in ctx.states.items() if s.valid})


def run_stages(stages: list[Stage], ctx: Context, *, require_inputs: bool = True,
               progress: Callable[[], None] | None = None) -> dict:
    """Run ``stages`` in order with the content-addressed cache; return ``{stage: status}``.

    ``require_inputs``: a stage whose ``inputs`` have no valid result is skipped (the stage
    commands of the CLI pass False: they check the files they need instead). ``progress`` is
    called before and after each stage (the pipeline rewrites summary.json there).
    """
    for st in stages:
        ctx.codes.setdefault(st.name, function_digest(st.run))
    codes = ctx.codes
    (ctx.out / STATE_DIR).mkdir(parents=True, exist_ok=True)
    configs = dict(ctx.stage_configs or {})
    configs.update({st.name: ctx.config for st in stages})
    for st in stages:
        if not _NAME.match(st.name):
            raise ValueError(f"run_stages: stage name {st.name!r} is not a plain identifier")
        if st.name not in ctx.order:
            ctx.order.append(st.name)
    status = {}
    for i, st in enumerate(stages, 1):
        tag = f"[{i}/{len(stages)}] {st.name}"
        names = tuple(st.inputs) + tuple(st.optional)
        evaluate(ctx.out, names, configs, codes, ctx.states)
        if require_inputs:
            bad = [n for n in st.inputs if not ctx.states[n].valid]
            if bad:
                up = ctx.states[bad[0]]
                reason = f"its input stage {bad[0]} is {up.status}"
                ctx.states[st.name] = StageState("skipped", reason, read_record(ctx.out, st.name)[0])
                status[st.name] = "skipped"
                ctx.log(f"{tag}: skipped, {reason}")
                continue
        upstream = {n: ctx.states[n].digest for n in names}
        rec, why = read_record(ctx.out, st.name)
        if rec is not None and rec["status"] == "done":
            why = _stale_reason(ctx.out, rec, ctx.config, codes[st.name], upstream)
            if why is None and not ctx.force:
                ctx.states[st.name] = StageState("cached", None, rec)
                status[st.name] = "cached"
                _sync_results(ctx)
                ctx.log(f"{tag}: inputs and outputs verified, reused")
                logger.debug(f"    {len(rec['inputs'])} input file(s), {len(rec['outputs'])} output file(s) and "
                             f"{len(rec['config'])} setting(s) verified against {_record_path(ctx.out, st.name)}")
                continue
        elif rec is not None:
            why = f"it {rec['status']} last time"
        why = "--force" if ctx.force else (why or "it never ran here")
        ctx.log(f"{tag}: {st.description} ... (runs: {why})")
        ctx.states[st.name] = StageState("running", f"running since {_now()} (pid {os.getpid()})", rec)
        # what depends on this stage is not current while it reruns (summary.json says so at once)
        for n in _dependents(ctx, st.name):
            if ctx.states[n].valid:
                ctx.states[n] = StageState("stale", f"its input stage {st.name} is being recomputed",
                                           ctx.states[n].record)
        _sync_results(ctx)
        if progress:
            progress()
        new = _execute(st, ctx, codes[st.name], upstream, rec)
        ctx.states[st.name] = new
        status[st.name] = new.status
        _sync_results(ctx)
        if new.status == "done":
            ctx.log(f"    done in {new.record['runtime_s']:.1f} s")
            logger.debug(f"    wrote {len(new.record['outputs'])} file(s); settings read: "
                         f"{', '.join(sorted(new.record['config'])) or 'none'}")
        elif new.status == "missing":
            ctx.log(f"    missing: {new.reason}")
        else:
            ctx.log(f"    FAILED: {new.reason}")
            if ctx.debug:
                ctx.log((read_record(ctx.out, st.name)[0] or {}).get("traceback") or "")
    return status


def _dependents(ctx: Context, name: str) -> list:
    """The stages whose results (by their records' upstream lists) depend on ``name``, transitively."""
    deps: set = set()
    grew = True
    while grew:
        grew = False
        for n, s in ctx.states.items():
            ups = set((s.record or {}).get("upstream") or ()) if s.record and s.record.get("status") == "done" else set()
            if n not in deps and n != name and (name in ups or ups & deps):
                deps.add(n)
                grew = True
    return sorted(deps)


# ----------------------------------------------------------------------------- the directory


def read_manifest(out) -> tuple[dict | None, str | None]:
    """The run directory's settings (``.stages/_manifest.json``), or None and what is wrong."""
    p = Path(out) / STATE_DIR / MANIFEST
    rel = f"{STATE_DIR}/{MANIFEST}"
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None, None
    except (OSError, ValueError) as exc:
        return None, f"{Path(out) / rel} is damaged ({one_line(exc)})"
    if (not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("checksum") != _checksum(doc)
            or not isinstance(doc.get("order"), list) or not isinstance(doc.get("configs"), dict)
            or not all(isinstance(n, str) and _NAME.match(n) for n in doc["order"])
            or not all(isinstance(doc["configs"].get(n), dict) for n in doc["order"])):
        return None, f"{Path(out) / rel} is damaged (checksum or fields)"
    return doc, None


def _write_manifest(out: Path, order: list, configs: dict) -> None:
    # summary.json and report.html describe the directory's settings: the old ones go before the
    # new settings are written (the command writes new ones right after)
    for name in DERIVED:
        with contextlib.suppress(FileNotFoundError):
            (out / name).unlink()
    _write_checked(out / STATE_DIR / MANIFEST, {"format": FORMAT, "order": list(order),
                                                "configs": {n: configs[n] for n in order}, "updated": _now()})


@contextlib.contextmanager
def _locked(out: Path):
    """One command at a time on a run directory (the lock goes with the process, even on kill)."""
    sd = out / STATE_DIR
    sd.mkdir(parents=True, exist_ok=True)
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    fd = os.open(sd / "lock", os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(fd, 32).decode(errors="replace").strip() or "?"
            raise RunDirectoryError(f"{out} is in use by another flexreshape command (pid {holder}); "
                                    "wait for it to finish or use another --out") from None
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        yield
    finally:
        os.close(fd)


def _clean_leftovers(out: Path) -> None:
    """Staging directories and temporary files of interrupted commands (under the lock)."""
    for p in (out / STATE_DIR).glob("*.partial"):
        shutil.rmtree(p, ignore_errors=True)
    atomic.remove_partials(out)


def _settings_change(old: dict | None, order: list, configs: dict) -> str | None:
    if old is None:
        return None
    diffs = []
    for n in order:
        was = old["configs"].get(n)
        if was is None:
            continue
        for k in sorted(set(was) | set(configs[n])):
            if k not in was or k not in configs[n] or _canon(was[k]) != _canon(configs[n][k]):
                a = _show(was[k]) if k in was else "unset"
                b = _show(configs[n][k]) if k in configs[n] else "unset"
                diffs.append(f"{k} {a} -> {b}")
    diffs = sorted(set(diffs))
    return ", ".join(diffs[:4]) + (", ..." if len(diffs) > 4 else "") if diffs else None


def summary_from(ctx: Context, status: dict | None = None) -> dict:
    """The summary.json content, from the valid stage records only.

    ``stages`` gives each stage's status, ``stage_reasons`` why a stage has no valid result,
    ``missing`` every stage without one, ``mode`` ``"quick"`` or ``"full"`` (:func:`run_mode`);
    the numbers of a failed, stale or killed stage are not shown. (``status`` is accepted for compatibility; ``ctx.states`` is what counts.)
    """
    order = list(ctx.order) or list(ctx.states)
    states = {n: ctx.states.get(n, StageState("missing", "it never ran in this directory")) for n in order}
    summary: dict = {"flexreshape_version": __version__}
    for n in order:
        if states[n].valid:
            summary.update(states[n].record["result"].get("summary", {}))
    summary["stages"] = {n: states[n].status for n in order}
    summary["stage_reasons"] = {n: states[n].reason for n in order if not states[n].valid and states[n].reason}
    summary["runtime_s"] = {n: states[n].record.get("runtime_s") for n in order if states[n].valid}
    summary["outputs"] = {n: sorted(states[n].record["outputs"]) for n in order if states[n].valid}
    configs = ctx.stage_configs or {}
    summary["settings"] = {n: configs.get(n, ctx.config) for n in order}
    # quick settings, or a stage that found its inputs short (the recordings of `twin --quick`)
    short = any(states[n].valid and states[n].record["result"].get("summary", {}).get("mode") == "quick"
                for n in order)
    summary["mode"] = "quick" if short else run_mode(summary["settings"].values())
    summary["missing"] = [n for n in order if not states[n].valid]
    return _jsonable(summary)


def run_mode(configs) -> str:
    """``"quick"`` when any of the stage settings ``configs`` has ``quick`` set (short records,
    fewer iterations: numbers not comparable with the paper's), else ``"full"``."""
    return "quick" if any(isinstance(c, Mapping) and c.get("quick") is True for c in configs) else "full"


def _write_outputs(ctx: Context, stages) -> dict:
    """summary.json (with the paper's numbers beside ours) and report.html."""
    from .report.html import write_report
    from .report.paper import PAPER

    summary = {**summary_from(ctx), "paper": PAPER}
    atomic.write_json(ctx.out / "summary.json", summary, indent=2, fsync=False)
    write_report(ctx, summary, stages)
    return summary


def default_config(*, quick=False, seed=0, figure_formats=("png",)) -> dict:
    """The configuration of the stages: record lengths, seed, G_exp order, input amplitude (V),
    the formats of the figures (``figure_files.figure_formats``; a list, as it is stored)."""
    from .figure_files import figure_formats as _formats

    # The paper's order 14 in both modes: with the local polynomial FRF estimate it keeps the
    # 45 Hz torsion mode and fits 99.3 / 98.4 % (docs/ident.md).
    return {"quick": bool(quick), "seed": int(seed), "gexp_order": 14, "ident_rms_v": 0.05,
            "figure_formats": list(_formats(figure_formats))}


def _known_stages(known, extra=()) -> list:
    known = list(known)
    names = {s.name for s in known}
    return known + [s for s in extra if s.name not in names]


def _run_interruptible(ctx: Context, stages: list, shown: list, *, require_inputs: bool) -> None:
    """run_stages with summary.json and report.html rewritten before each stage; on Ctrl-C the
    running stage is written down as interrupted before the interrupt goes on."""
    try:
        run_stages(stages, ctx, require_inputs=require_inputs, progress=lambda: _write_outputs(ctx, shown))
    except KeyboardInterrupt:
        for n, s in ctx.states.items():
            if s.status == "running":
                ctx.states[n] = StageState("killed", "interrupted (Ctrl-C) while running; no result")
        _write_outputs(ctx, shown)
        raise


def run_pipeline(out, stages: list[Stage], config: dict, *, force=False, log=None, debug=False,
                 report_stages=None, on_progress=None, preload=()) -> dict:
    """Run ``stages`` with one ``config`` on the run directory ``out``; write summary.json and
    report.html (at the start, before each stage that runs and at the end, so that a killed run
    leaves an honest summary).

    A directory last run with other settings takes this run's: its results made with the old
    settings are stale (listed with the reason, never shown as current) until recomputed.
    ``on_progress``: see :attr:`Context.on_progress`. The stages' process pools are one pool
    (:func:`~flexreshape.parallel.keep_pool`); when a stage is to run, its workers start at once
    and import the modules ``preload`` while the first stages run.
    """
    ctx = Context(Path(out), dict(config), force=force, debug=debug, on_progress=on_progress)
    if log is not None:
        ctx.log = log
    ctx.out.mkdir(parents=True, exist_ok=True)
    stages = list(stages)
    shown = list(report_stages) if report_stages is not None else stages
    ctx.codes = stage_codes(_known_stages(shown, stages))
    with _locked(ctx.out), _hash_scope():
        _clean_leftovers(ctx.out)
        old, problem = read_manifest(ctx.out)
        if problem:
            ctx.log(f"{problem}; rebuilt from this run's settings")
        order = [s.name for s in stages]
        configs = {n: dict(config) for n in order}
        change = _settings_change(old, order, configs)
        if change:
            ctx.log(f"{ctx.out} was last run with other settings ({change}): the stages that read them are "
                    "listed as stale until they are recomputed")
        _write_manifest(ctx.out, order, configs)
        ctx.order, ctx.stage_configs = order, configs
        evaluate(ctx.out, order, configs, ctx.codes, ctx.states)
        _write_outputs(ctx, shown)
        # the stages' process pools are one pool: its workers start and import once per run
        todo = any(not ctx.states[st.name].valid for st in stages) or force
        with keep_pool(preload if todo else ()):
            _run_interruptible(ctx, stages, shown, require_inputs=True)
        return _write_outputs(ctx, shown)


def run_one(out, stage: Stage, config: dict, *, force=False, log=None, debug=False,
            requires: dict | None = None, known=(), on_progress=None) -> dict:
    """Run one stage on the run directory ``out`` and rewrite summary.json and report.html.

    The other stages of the directory keep their settings (the manifest) and are judged from
    their records; those downstream of this stage turn stale when its result changes.
    ``requires`` maps run-directory files the stage needs to a hint naming the command that
    makes them: a missing or unverified one is refused before the stage runs. ``known``: the
    stages of the cycle the directory belongs to (their records are judged against the source
    they run and listed in the report; e.g. ``stages.default_stages()``). ``on_progress``: see
    :attr:`Context.on_progress`.
    """
    ctx = Context(Path(out), dict(config), force=force, debug=debug, on_progress=on_progress)
    if log is not None:
        ctx.log = log
    ctx.out.mkdir(parents=True, exist_ok=True)
    shown = _known_stages(known, [stage])
    ctx.codes = stage_codes(shown)
    with _locked(ctx.out), _hash_scope():
        _clean_leftovers(ctx.out)
        old, problem = read_manifest(ctx.out)
        if problem:
            ctx.log(f"{problem}; rebuilt (the other stages' settings are unknown: they show as stale)")
        order = list(old["order"]) if old else []
        configs = dict(old["configs"]) if old else {}
        if stage.name not in order:
            order.append(stage.name)
        configs[stage.name] = dict(config)
        code = ctx.codes
        ctx.order, ctx.stage_configs = order, configs
        evaluate(ctx.out, order, configs, code, ctx.states)
        trusted, claimed = _trusted(ctx.states)
        for rel, hint in (requires or {}).items():
            if rel in trusted:
                continue
            p = ctx.out / rel
            if not p.exists():
                raise RunDirectoryError(f"{p} is missing; {hint}")
            owner = claimed.get(rel)
            st = ctx.states.get(owner) if owner else None
            why = (f"stage {owner} is {st.status}" + (f" ({st.reason})" if st.reason else "")) if st \
                else "no stage record of this directory wrote it"
            raise RunDirectoryError(f"{p} is not verified: {why}; {hint}")
        _write_manifest(ctx.out, order, configs)
        _run_interruptible(ctx, [stage], shown, require_inputs=False)
        # the stages downstream of this one are judged again against its new result
        keep = {stage.name: ctx.states[stage.name]}
        ctx.states.clear()
        ctx.states.update(keep)
        evaluate(ctx.out, order, configs, code, ctx.states)
        return _write_outputs(ctx, shown)


def report(out, stages=()) -> dict:
    """summary.json and report.html of ``out`` from its valid stage records (nothing is run).

    ``stages``: the stages of the cycle the directory belongs to (judged against the source they
    run, and listed in the report); a stage of the directory not among them is judged against
    the whole package's source.
    """
    out = Path(out)
    sd = out / STATE_DIR
    if not sd.is_dir() or not any(p.suffix == ".json" for p in sd.iterdir()):
        raise RunDirectoryError(f"{out} holds no stage results")
    with _hash_scope():
        manifest, problem = read_manifest(out)
        if manifest is None:
            raise RunDirectoryError(
                (problem or f"{out / STATE_DIR / MANIFEST} is missing (a run directory of an older "
                 "flexreshape, or not one at all)")
                + ": the run's settings are unknown; rerun reproduce or the stage commands")
        ctx = Context(out, {}, order=list(manifest["order"]), stage_configs=dict(manifest["configs"]),
                      codes=stage_codes(stages))
        try:  # when no command runs on the directory, a running-marker is a killed run
            with _locked(out):
                evaluate(out, ctx.order, ctx.stage_configs, ctx.codes, ctx.states)
        except (RunDirectoryError, OSError):
            ctx.states.clear()
            evaluate(out, ctx.order, ctx.stage_configs, ctx.codes, ctx.states, locked=False)
        return _write_outputs(ctx, _known_stages(stages))
