"""skillfield from Python: drive the running system, write a skill, train a network.

- :class:`Client` talks to the system of a namespace (what ``skillfield status --json``,
  ``skill list --json``, ``task set``, ``skill start`` and ``reach`` do), and :func:`launch`
  starts a system for the length of a ``with`` block.
- :class:`Skill` and :func:`run_skill`: a skill written in Python, run on the same loop as a
  Rust skill process (the arbiter cannot tell them apart).
- :func:`train` and :class:`Network`: train a skill from numpy arrays or a CSV file, save the
  skill file the CLI and the services load, query it (Eq. 11).

Errors are the exceptions of :mod:`skillfield.errors`, carrying the CLI's messages.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _native
from ._native import MotorField, Network
from .errors import (
    FailedError,
    InvalidInputError,
    NotRunningError,
    RefusedError,
    SkillfieldError,
    TimeoutError,
)

__all__ = [
    "DEFAULT_NAMESPACE",
    "Client",
    "Launched",
    "launch",
    "Skill",
    "State",
    "Target",
    "MotorField",
    "motor_field",
    "run_skill",
    "train",
    "Network",
    "SkillfieldError",
    "NotRunningError",
    "InvalidInputError",
    "RefusedError",
    "TimeoutError",
    "FailedError",
]

#: The namespace the CLI uses without ``--namespace``.
DEFAULT_NAMESPACE: str = _native.DEFAULT_NAMESPACE

PathLike = Union[str, "os.PathLike[str]"]


def _floats(what: str, values: Any) -> list:
    """``values`` (a number or a sequence of numbers) as a list of floats."""
    a = np.atleast_1d(np.asarray(values, dtype=np.float64))
    if a.ndim != 1:
        raise InvalidInputError(f"{what}: a number or a 1-D sequence of numbers, not shape {a.shape}")
    return [float(v) for v in a]


def _nan_for_none(row: Dict[str, Any]) -> Dict[str, Any]:
    # JSON has no NaN: the Rust side writes it as null.
    return {k: (math.nan if v is None else v) for k, v in row.items()}


class Client:
    """A connection to the system running in namespace ``namespace``.

    Opening one needs no running system; each query finds out whether one runs (and raises
    :class:`NotRunningError` if not). Use it as a context manager, or call :meth:`close`.
    """

    def __init__(self, namespace: str = DEFAULT_NAMESPACE) -> None:
        self._native: Optional[_native.NativeClient] = _native.NativeClient(namespace)
        self._namespace = namespace

    @property
    def namespace(self) -> str:
        """The namespace."""
        return self._namespace

    def _c(self) -> "_native.NativeClient":
        if self._native is None:
            raise SkillfieldError(f"the client of namespace `{self._namespace}` is closed")
        return self._native

    def status(self) -> Dict[str, Any]:
        """What ``skillfield status --json`` prints: ``namespace``, ``arbiter``, ``simulator``,
        ``command``, ``skills``, ``launcher``."""
        return json.loads(self._c().status_json())

    def skills(self) -> list:
        """The ``skills`` of ``skillfield skill list --json``: one dict per skill (``name``,
        ``host``, ``priority``, ``rate_hz``, ``age_ms``, ``state``, ``task_error``, ...)."""
        return json.loads(self._c().skills_json())

    def task_fields(self) -> list:
        """The fields that have a task now."""
        return list(self._c().task_fields())

    def set_task(self, field: str, values: Any, relation: str = "=") -> None:
        """Sets the task on ``field`` (checked against the running skills' task fields): the
        field at ``values`` (``relation="="``) or at or above them (``">="``)."""
        self._c().set_task(field, _floats(f"task `{field}`", values), relation)

    def clear_task(self, field: str) -> None:
        """Clears the task on ``field``."""
        self._c().clear_task(field)

    def start_skill(
        self,
        path: PathLike,
        name: Optional[str] = None,
        priority: float = 1.0,
        **options: Any,
    ) -> Dict[str, Any]:
        """Starts the skill file ``path`` and waits until the arbiter has taken it in, through
        the namespace's launcher where one runs (it then supervises the skill), else as a
        process of its own. Options as ``skill start`` takes them: ``tasks`` (a dict
        ``{field: values}`` or a list of ``"FIELD=v1,v2"`` / ``"FIELD>=v"``), ``climb``,
        ``climb_slope`` (``"learned"``/``"observed"``), ``restart`` (``"on-failure"``/
        ``"never"``), ``timeout`` (s, default 20). Returns ``name``, ``pid``, ``log``,
        ``supervisor``, ``restart``, ``state``."""
        known = {"tasks", "climb", "climb_slope", "restart", "timeout"}
        unknown = sorted(set(options) - known)
        if unknown:
            raise InvalidInputError(
                f"start_skill: unknown option {unknown[0]!r} (options: {', '.join(sorted(known))})"
            )
        tasks = options.get("tasks") or []
        if isinstance(tasks, Mapping):
            tasks = [
                f"{f}=" + ",".join(repr(v) for v in _floats(f"task `{f}`", vals)) for f, vals in tasks.items()
            ]
        doc = self._c().start_skill(
            os.fspath(path),
            name,
            float(priority),
            [str(t) for t in tasks],
            bool(options.get("climb", False)),
            str(options.get("climb_slope", "learned")),
            options.get("restart"),
            float(options.get("timeout", 20.0)),
        )
        return json.loads(doc)

    def stop_skill(self, name: str) -> None:
        """Stops the running skill ``name`` (through the launcher if it supervises it, else
        over the bus) and waits until it is gone."""
        self._c().stop_skill(name)

    def skill_names(self) -> list:
        """The names of the skills registered on the bus (also those the arbiter has not
        taken in yet)."""
        return list(self._c().skill_names())

    def system_file(self) -> Optional[str]:
        """The system file of the namespace's launcher, if one runs."""
        return self._c().system_file()

    def reach(
        self,
        target: Sequence[float],
        timeout: float = 10.0,
        *,
        tasks: Optional[Mapping[str, float]] = None,
        tolerance: float = 1e-3,
        settle: float = 5e-5,
        settle_window: float = 0.3,
        joints: Optional[Sequence[str]] = None,
    ) -> Dict[str, Any]:
        """Sets the hand task ``target`` (x, y, z in metres; ``tasks`` first sets 1-D tasks of
        other skills), waits until the target ends (settled, timed out, or no solution) and
        returns its result row as a dict with the columns of ``reach``'s CSV: ``target_*``,
        ``task_*``, the joints, ``hand_*``, ``error_m``, ``cycles``, ``reselections``,
        ``set_unix_s``, ``seconds``, ``arrived_s``, ``first_command_s``, ``selected_*``,
        ``start_*``, ``status`` (``converged`` within ``tolerance``, ``missed``, ``timeout``,
        ``no-solution``). The joints are named after the launcher's system file, or
        ``joints``."""
        row = self._c().reach(
            _floats("target", target),
            [(str(k), float(v)) for k, v in (tasks or {}).items()],
            None if joints is None else [str(j) for j in joints],
            float(timeout),
            float(tolerance),
            float(settle),
            float(settle_window),
        )
        return _nan_for_none(json.loads(row))

    def close(self) -> None:
        """Closes the connection (its bus ports); what is left of an unused namespace goes."""
        if self._native is not None:
            self._native = None
            try:
                _native.remove_if_unused(self._namespace)
            except SkillfieldError:
                pass

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Client(namespace={self._namespace!r})"


class Launched:
    """A system started by :func:`launch`: ``namespace``, ``pid``, ``log``; :meth:`client`,
    :meth:`stop`. Leaving the ``with`` block stops it."""

    def __init__(self, system: PathLike, namespace: str, timeout: float, log: Optional[PathLike]) -> None:
        self.system = os.fspath(system)
        self.namespace = namespace
        if log is None:
            fd, log = tempfile.mkstemp(prefix=f"skillfield-launch-{namespace}-", suffix=".log")
            os.close(fd)
        self.log = os.fspath(log)
        exe = _native.skillfield_exe()
        with open(self.log, "wb") as out:
            # Its own session: on a hard stop the whole group goes, grandchildren included.
            self._proc = subprocess.Popen(
                [exe, "launch", self.system, "--namespace", namespace],
                stdin=subprocess.DEVNULL,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        self.pid = self._proc.pid
        try:
            self._wait_up(timeout)
        except BaseException:
            self.stop()
            raise

    def _log_text(self) -> str:
        try:
            with open(self.log, encoding="utf-8", errors="replace") as f:
                return f.read()
        except OSError:
            return ""

    def _wait_up(self, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while True:
            text = self._log_text()
            if "running in namespace" in text:
                return
            if self._proc.poll() is not None:
                raise FailedError(
                    f"skillfield launch {self.system} ended (exit status {self._proc.returncode}) before the system ran; its log ({self.log}):\n{text.rstrip()}"
                )
            if "not every skill joined" in text:
                raise TimeoutError(f"not every skill of {self.system} joined within 30 s; log: {self.log}")
            if time.monotonic() > deadline:
                raise TimeoutError(f"the system {self.system} did not start within {timeout} s; log: {self.log}")
            time.sleep(0.05)

    def running(self) -> bool:
        """Whether the launcher still runs."""
        return self._proc.poll() is None

    def client(self) -> Client:
        """A :class:`Client` of the system's namespace."""
        return Client(self.namespace)

    def stop(self, grace: float = 15.0) -> int:
        """Stops the system (SIGTERM to the launcher, which stops its processes; after
        ``grace`` seconds SIGKILL to the whole group) and reaps it; returns its exit status."""
        if self._proc.poll() is None:
            self._proc.send_signal(signal.SIGTERM)
            try:
                self._proc.wait(timeout=grace)
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(self._proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                self._proc.wait()
        # Whatever the launcher's processes left (a SIGKILL'd child, say) goes with the group.
        try:
            os.killpg(self._proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            _native.remove_if_unused(self.namespace)
        except SkillfieldError:
            pass
        return self._proc.returncode

    def __enter__(self) -> "Launched":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()


def launch(
    system: PathLike,
    namespace: str = DEFAULT_NAMESPACE,
    *,
    timeout: float = 600.0,
    log: Optional[PathLike] = None,
) -> Launched:
    """Starts ``system`` (a system file) in ``namespace`` as ``skillfield launch`` does, and
    returns once every skill has joined (a missing skill file is trained first: allow for
    it in ``timeout``). Use it in a ``with`` block: leaving it stops the system. The
    ``skillfield`` binary is ``$SKILLFIELD_BIN`` or the first on ``PATH``. The launcher's
    output goes to ``log`` (default: a temporary file, ``.log`` of the result)."""
    return Launched(system, namespace, timeout, log)


@dataclass(frozen=True)
class State:
    """The simulator's state as a skill observes it."""

    #: Joint angles (rad), one per joint of the motor field.
    joints: np.ndarray
    #: Hand position (m).
    hand: np.ndarray
    #: The posture-quality sensor (1 mid-range, 0 at a limit).
    quality: float
    #: The state's sequence number.
    seq: int
    #: Whether the joints move toward a command.
    moving: bool


@dataclass(frozen=True)
class Target:
    """The task target on one of a skill's task fields."""

    #: One value per dimension of the field.
    values: np.ndarray
    #: ``"="`` (the field at these values) or ``">="`` (at or above them).
    relation: str


def _task_fields(spec: Any) -> list:
    """``task_fields`` as ``[(name, [(lo, hi), ...]), ...]``."""
    if not spec:
        return []
    if not isinstance(spec, Mapping):
        raise InvalidInputError(
            "task_fields: a dict {field: [(lo, hi), ...]} (one range per dimension; (lo, hi) for a 1-D field)"
        )
    out = []
    for name, ranges in spec.items():
        r = np.asarray(ranges, dtype=np.float64)
        if r.shape == (2,):
            r = r.reshape(1, 2)
        if r.ndim != 2 or r.shape[1] != 2:
            raise InvalidInputError(f"task_fields[{name!r}]: (lo, hi) pairs, one per dimension, not {ranges!r}")
        out.append((str(name), [(float(lo), float(hi)) for lo, hi in r]))
    return out


class Skill:
    """A skill written in Python. Subclass it:

    - ``task_fields``: the task fields it serves, ``{name: [(lo, hi), ...]}`` with one range
      per dimension (the CLI and :meth:`Client.set_task` check tasks against them); none
      (the default) for a skill that always contributes.
    - ``respond(self, state, tasks)``: called at the skill's rate once a simulator state has
      come, with the :class:`State` and the targets of its task fields that are set
      (``{field: Target}``). Return an array over the motor field (``self.motor.units``
      values, flat or in ``self.motor.shape``; activations >= 0, finite) or ``None`` for no
      contribution. An array is the skill's response: the arbiter superposes it by priority
      (Eq. 19) as it does a Rust skill's. A float32 C-contiguous array is read in place; any
      other is converted (one copy).
    - optionally ``local_model(self, state)``: ``(jacobian, error)`` with the jacobian of the
      skill's task value by the joints (shape ``(m, joints)``, task units per radian) and
      the error toward its target (length ``m``, task units), or ``None``; the arbiter's
      refinement composes it by priority. It is called right after a ``respond`` that
      returned an array (keep the target ``respond`` saw on ``self``). Without it the
      refinement ignores the skill (as with ``--no-refine``).
    - optionally ``start(self)``: called once before the first response, with ``self.motor``
      set (to precompute a response).

    ``self.motor`` is the system's :class:`MotorField` (``shape``, ``ranges``,
    ``centers()``). Run it with :func:`run_skill`.
    """

    #: The task fields it serves.
    task_fields: Mapping[str, Any] = {}
    #: Its name on the bus (default: the class's name in lower case).
    name: Optional[str] = None
    #: The system's motor field, set by :func:`run_skill`.
    motor: MotorField

    def start(self) -> None:
        """Called once by :func:`run_skill` before the first response."""

    def respond(self, state: State, tasks: Dict[str, Target]) -> Optional[np.ndarray]:
        """The response over the motor field, or ``None`` (see the class)."""
        raise NotImplementedError("a Skill implements respond(self, state, tasks)")

    def _sf_tick(self, joints, hand, quality, seq, moving, tasks):  # called by the loop
        state = State(joints, hand, quality, seq, moving)
        targets = {k: Target(v, rel) for k, (v, rel) in tasks.items()}
        r = self.respond(state, targets)
        if r is None:
            return None
        r = np.asarray(r)
        if r.dtype != np.float32 or not r.flags.c_contiguous:
            r = np.ascontiguousarray(r, dtype=np.float32)
        model = None
        local = getattr(self, "local_model", None)
        if local is not None:
            m = local(state)
            if m is not None:
                j, e = m
                j = np.ascontiguousarray(np.atleast_2d(np.asarray(j, dtype=np.float64)))
                e = np.ascontiguousarray(np.atleast_1d(np.asarray(e, dtype=np.float64)))
                model = (j, e)
        return (r, model)


def motor_field(system: Optional[PathLike] = None, namespace: Optional[str] = None) -> MotorField:
    """The motor field of a system file, or of the system the launcher of ``namespace``
    runs."""
    return _native.motor_field(None if system is None else os.fspath(system), namespace)


def run_skill(
    skill: Skill,
    namespace: str = DEFAULT_NAMESPACE,
    name: Optional[str] = None,
    priority: float = 1.0,
    system: Optional[PathLike] = None,
    rate_hz: float = 100.0,
) -> int:
    """Runs ``skill`` as a skill process of the system in ``namespace`` until Ctrl-C,
    SIGTERM, or a stop from the CLI (``skillfield skill stop NAME``) or
    :meth:`Client.stop_skill`; returns the responses it published. It runs on the loop of
    the Rust skill process: announce, info, response header with the motor field's hash and
    ``priority``, the stale limit, the stop request; the arbiter treats it exactly like a
    Rust skill. The motor field comes from ``system`` (a system file), else from the
    system the namespace's launcher runs. An exception of ``respond`` (or a bad array) stops
    the skill cleanly and is raised here. Nothing is left behind on the bus."""
    if not isinstance(skill, Skill):
        raise InvalidInputError(f"run_skill: a skillfield.Skill, not {type(skill).__name__}")
    motor = motor_field(system=system, namespace=None if system is not None else namespace)
    skill.motor = motor
    fields = _task_fields(getattr(skill, "task_fields", None))
    name = name or skill.name or type(skill).__name__.lower()
    skill.start()
    # The loop's wait set takes SIGINT and SIGTERM (it stops cleanly on them); the
    # interpreter's handlers come back afterwards.
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _native.run_skill(skill, namespace, name, float(priority), motor, fields, float(rate_hz))
    finally:
        for s, h in saved.items():
            if h is not None:
                signal.signal(s, h)


def train(spec_path: PathLike, data: Any, columns: Optional[Sequence[str]] = None) -> Network:
    """Trains the skill of spec ``spec_path`` (TOML, as ``skillfield train --skill``) on
    ``data``: a CSV file path (as ``--data``), a 2-D float array with ``columns`` naming its
    columns, a structured numpy array (its field names are the columns), or anything with
    ``columns`` and ``to_numpy()`` (a pandas DataFrame). Returns the :class:`Network`;
    ``save(path)`` writes the skill file. The same data gives the same fields, field hashes
    and weights as ``skillfield train``."""
    spec = os.fspath(spec_path)
    if isinstance(data, (str, os.PathLike)):
        if columns is not None:
            raise InvalidInputError("train: a CSV file names its columns in its header; leave out columns=")
        return _native.train_csv(spec, os.fspath(data))
    if columns is None and hasattr(data, "columns") and hasattr(data, "to_numpy"):
        columns = [str(c) for c in data.columns]
        data = data.to_numpy(dtype=np.float64)
    a = np.asarray(data)
    if a.dtype.names is not None:
        if columns is not None:
            raise InvalidInputError("train: a structured array names its columns; leave out columns=")
        columns = list(a.dtype.names)
        a = np.column_stack([np.asarray(a[c], dtype=np.float64) for c in columns]) if len(a) else np.zeros((0, len(columns)))
    if columns is None:
        raise InvalidInputError("train: columns=[...] must name the columns of a plain array")
    if a.ndim != 2:
        raise InvalidInputError(f"train: data must be 2-D (rows x columns), not shape {a.shape}")
    try:
        a = np.ascontiguousarray(a, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise InvalidInputError(f"train: data must be numbers: {e}") from None
    return _native.train_array(spec, [str(c) for c in columns], a, f"numpy array ({a.shape[0]} rows)")
