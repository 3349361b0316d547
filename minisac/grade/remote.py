"""The grader's end of a sandbox: start it, send it a job, and call the student's code remotely.

:class:`Session` runs one exercise. After the sandbox has run the cells, the student's function
comes back as a :class:`RemoteObject`: calling it pickles the arguments to the sandbox, which
calls the real function and answers with data only (see :mod:`minisac.grade.wire`). So an
unchanged ``minisac.check`` function, run here in the grader, drives the student's code there:

* arguments the student's code changes in place (arrays, tensors, modules, optimisers, random
  generators, lists, dicts) are copied back after the call;
* the global random states (torch, numpy, random) travel both ways with every call, so a check
  that seeds, calls the student, re-seeds and calls the reference sees the same samples;
* a tensor that carries an autograd graph in the sandbox comes back as the output of a
  :class:`torch.autograd.Function` whose backward asks the sandbox for the vector-Jacobian
  product, so ``loss.backward()`` in the check fills ``.grad`` of the check's own tensors and
  module parameters, as if the function had run here;
* anything that cannot travel as data (a student's class instance, a module, a distribution)
  stays in the sandbox and comes back as another :class:`RemoteObject` (calls, attributes,
  items, ``len``, iteration and ``np.asarray`` work on it).

Failures of the sandbox raise :class:`SandboxFailure` subclasses, which are BaseExceptions so
that the ``except Exception`` inside a check cannot swallow them.
"""

from __future__ import annotations

import builtins
import json
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from minisac.grade import isolation, stubs, wire
from minisac.grade.wire import ProtocolError

__all__ = [
    "Limits",
    "Zygote",
    "Session",
    "RemoteObject",
    "RemoteError",
    "SandboxFailure",
    "SandboxTimeout",
    "SandboxDied",
    "SandboxOutOfMemory",
    "SandboxExit",
    "StudentCellError",
    "MissingDefinition",
    "GraderError",
    "ProtocolError",
    "describe_status",
]


@dataclass(frozen=True)
class Limits:
    """Per-exercise limits. ``cell_budget_s``: time for each earlier cell (None: a third).

    ``time_scale`` multiplies every time limit, the exercises' own included, on a machine
    slower than the one the budgets were set on (see ``Grader.limits_for``).
    """

    timeout_s: float = 60.0
    memory_mb: int = 3072
    file_mb: int = 64
    # The job folder's size cap (bubblewrap's --size on the sandbox's tmpfs): every byte a job
    # writes is the grading machine's memory. Without bubblewrap only file_mb bounds a file.
    disk_mb: int = 256
    cell_budget_s: float | None = None
    landlock: bool = True
    extra_read_roots: tuple[str, ...] = ()
    isolation: bool = True  # bubblewrap namespaces when available (off: debugging only)
    require_isolation: bool = False  # refuse to grade without them
    time_scale: float = 1.0

    @property
    def budget(self) -> float:
        return (
            self.cell_budget_s if self.cell_budget_s is not None else max(self.timeout_s / 3, 1.0)
        )


# --------------------------------------------------------------------------- failures


class SandboxFailure(BaseException):
    """The student's code could not be run or asked to completion. ``message`` is for them."""

    status = "error"

    def __init__(self, message: str):
        super().__init__(message)
        self.message = message


class SandboxTimeout(SandboxFailure):
    status = "timeout"


class SandboxDied(SandboxFailure):
    """The sandbox process ended (``os._exit``, a crash, a kill) in the middle of a request."""


class SandboxOutOfMemory(SandboxFailure):
    pass


class SandboxDiskFull(SandboxFailure):
    """The student's code filled its job folder (the tmpfs's size cap) or wrote a too-large file."""


class SandboxExit(SandboxFailure):
    """The student's code called ``sys.exit`` / raised SystemExit."""


class StudentCellError(SandboxFailure):
    """The graded cell itself raised while it was run (a syntax error, a NameError, ...)."""


class MissingDefinition(SandboxFailure):
    """The graded cell ran but does not define the name the check is called with."""


class GraderError(SandboxFailure):
    """A problem on the grader's side (e.g. a check whose arguments cannot be pickled)."""


class RemoteError(Exception):
    """An exception raised by the student's code in the sandbox, of a non-builtin type."""

    remote_type = "Exception"


_REMOTE_TYPES: dict[str, type] = {}


# The builtin exceptions an error reply may name, listed here (never looked up by that name).
_BUILTIN_EXCEPTIONS = {
    name: value
    for name, value in vars(builtins).items()
    if isinstance(value, type) and issubclass(value, Exception)
}


def _remote_exception(module: str, name: str, message: str, where: str) -> Exception:
    text = f"{message} ({where})" if where else message
    if module == "builtins":
        kind = _BUILTIN_EXCEPTIONS.get(name)
        if kind is not None:
            try:
                return kind(text)
            except Exception:
                pass
    safe = "".join(c for c in name.split(".")[-1] if c.isalnum() or c == "_")[:60] or "Error"
    kind = _REMOTE_TYPES.get(safe)
    if kind is None:
        kind = type(safe, (RemoteError,), {"remote_type": f"{module}.{name}"})
        _REMOTE_TYPES[safe] = kind
    return kind(text)


def describe_status(status: int | None, stderr_tail: str = "") -> str:
    """A student-facing reason for how the sandbox process ended."""
    if status is None:
        return "the grading process ended unexpectedly"
    if os.WIFSIGNALED(status):
        sig = os.WTERMSIG(status)
        if sig == signal.SIGXCPU:
            return "your code used more CPU time than allowed"
        if sig == signal.SIGSEGV:
            reason = "your code crashed the Python process (segmentation fault)"
        elif sig == signal.SIGKILL:
            reason = "the grading process was killed (probably out of memory)"
        else:
            reason = f"the grading process was killed by signal {signal.Signals(sig).name}"
    else:
        code = os.WEXITSTATUS(status)
        reason = f"your code ended the grading process (exit code {code}, e.g. os._exit)"
    if stderr_tail.strip():
        reason += "\nLast lines it printed to stderr:\n" + stderr_tail.rstrip()
    return reason


# --------------------------------------------------------------------------- zygote

_MINISAC_DIR = Path(__file__).resolve().parent.parent
_SPARE_PROCESSES = 32  # tasks (threads included) a child may start beyond its uid's count


def _tasks_of(uid: int | None) -> int:
    """How many tasks (threads) processes of ``uid`` (None: any) run now, from /proc."""
    total = 0
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/status", "rb") as status:
                fields = dict(
                    line.split(b":", 1) for line in status.read().splitlines() if b":" in line
                )
            if uid is None or int(fields[b"Uid"].split()[0]) == uid:
                total += int(fields[b"Threads"])
        except (OSError, KeyError, ValueError):
            continue
    return total


class Zygote:
    """A forking server with the heavy libraries imported; one per grading worker.

    With ``bwrap`` (see :mod:`minisac.grade.isolation`) it runs inside bubblewrap's namespaces.
    ``copies`` is the folder of per-exercise package copies (:mod:`minisac.grade.stubs`) and
    ``zygote_package`` the package the zygote itself imports; ``binds`` are further folders the
    sandbox may read.
    """

    def __init__(
        self,
        preimports: list[str] | None = None,
        *,
        bwrap: str | None = None,
        copies: Path | None = None,
        zygote_package: Path | None = None,
        binds: list[str] | None = None,
        disk_mb: int | None = None,
    ):
        self.disk_mb = disk_mb
        self.preimports = sorted(set(preimports or []) | {"numpy"})
        self.bwrap = bwrap if copies is not None and zygote_package is not None else None
        self.copies = copies
        self.zygote_package = zygote_package
        self.binds = list(binds or [])
        self.uid = isolation.sandbox_uid() if self.bwrap else None
        self.process: subprocess.Popen | None = None
        self.ctrl: socket.socket | None = None
        self.base = tempfile.mkdtemp(prefix="minisac-grade-")
        self.info: dict = {}

    @property
    def isolated(self) -> bool:
        return self.bwrap is not None

    def package_for(self, key: str) -> str | None:
        """Where the sandbox finds the package copy for exercise ``key`` (None: no copies)."""
        if self.copies is None:
            return None
        where = isolation.SANDBOX_COPIES if self.isolated else str(self.copies)
        return os.path.join(where, stubs.copy_name(key))

    def _command(self, theirs: int) -> list[str]:
        code = (
            "import sys, json; from minisac.grade.sandbox import zygote_main; "
            "zygote_main(int(sys.argv[1]), json.loads(sys.argv[2]), json.loads(sys.argv[3]))"
        )
        options = {"uid": self.uid, "sweep": self.isolated}
        python = [sys.executable, "-I", "-c", code, str(theirs)]
        python += [json.dumps(self.preimports), json.dumps(options)]
        if not self.isolated:
            return python
        prefix = isolation.bwrap_argv(
            self.bwrap,
            minisac_dir=str(_MINISAC_DIR),
            package_copy=str(self.zygote_package),
            sandbox_copies=str(self.copies),
            extra=self.binds,
            tmp_mb=self.disk_mb,
        )
        return prefix + python

    def start(self) -> None:
        from minisac.grade.sandbox import NO_RENDERING

        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        env = {k: os.environ[k] for k in ("PATH", "LANG", "LC_ALL") if k in os.environ}
        home = "/tmp" if self.isolated else self.base  # inside bubblewrap: its private /tmp
        env.update(
            HOME=home,
            TMPDIR=home,
            MPLBACKEND="Agg",
            MUJOCO_GL=NO_RENDERING,
            OMP_NUM_THREADS="1",
            MKL_NUM_THREADS="1",
            OPENBLAS_NUM_THREADS="1",
            NUMEXPR_NUM_THREADS="1",
            MPLCONFIGDIR=os.path.join(home, ".matplotlib"),
        )
        self._log = open(os.path.join(self.base, "zygote.log"), "ab")
        self.process = subprocess.Popen(
            self._command(theirs.fileno()),
            pass_fds=[theirs.fileno()],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.DEVNULL,
            stderr=self._log,
            cwd=self.base,
            env=env,
            start_new_session=True,
        )
        theirs.close()
        self.ctrl = ours
        try:
            self.info = self._ask({"cmd": "info"}, timeout=120)
        except (OSError, EOFError, ValueError) as err:
            self._log.flush()
            with open(os.path.join(self.base, "zygote.log"), "rb") as log:
                tail = log.read()[-2000:].decode("utf-8", "replace")
            raise GraderError(f"the sandbox could not start ({err}):\n{tail}") from None

    def _ask(self, command: dict, fds: list[int] = (), timeout: float = 30) -> dict:
        assert self.ctrl is not None
        socket.send_fds(self.ctrl, [json.dumps(command).encode()], list(fds))
        self.ctrl.settimeout(timeout)
        try:
            answer = self.ctrl.recv(1 << 20)
        finally:
            self.ctrl.settimeout(None)
        if not answer:
            raise EOFError("the sandbox zygote is gone")
        return json.loads(answer)

    @property
    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def spawn(
        self, limits: Limits, read_roots: list[str], package: str | None = None
    ) -> tuple[socket.socket, int, Any]:
        """Fork a locked-down child. Returns (its socket, its pid, the file of its stderr).

        Its stdout and stderr go to unnamed files that only the grader holds by descriptor:
        nothing is read back from the sandbox's folders by name.
        """
        if not self.alive:
            self.close()
            self.start()
        ours, theirs = socket.socketpair(socket.AF_UNIX, socket.SOCK_STREAM)
        out = tempfile.TemporaryFile(dir=self.base)
        err = tempfile.TemporaryFile(dir=self.base)
        command = {
            "cmd": "spawn",
            "memory_mb": limits.memory_mb,
            "cpu_s": int(limits.timeout_s) + 2,
            "file_mb": limits.file_mb,
            "read_roots": read_roots,
            "landlock": limits.landlock,
            "package": package,
            "nproc": self.nproc_limit(),
        }
        try:
            answer = self._ask(command, [theirs.fileno(), out.fileno(), err.fileno()])
        finally:
            theirs.close()
            out.close()
        return ours, int(answer["pid"]), err

    def nproc_limit(self) -> int | str | None:
        """RLIMIT_NPROC for a child: the tasks its uid already runs, plus a margin.

        ``"namespace"`` when the zygote runs as a uid of its own: it counts them itself, in its
        PID namespace. None as root without bubblewrap: the kernel never enforces it for root.
        """
        if self.uid is not None:
            return "namespace"  # the uid runs only this sandbox: the zygote counts its tasks
        if os.geteuid() == 0:
            return None
        return _tasks_of(os.geteuid()) + _SPARE_PROCESSES

    def reap(self, pid: int) -> int | None:
        """Kill the child's process group (if still there) and return its wait status."""
        try:
            return self._ask({"cmd": "reap", "pid": pid}, timeout=30).get("status")
        except (OSError, EOFError, ValueError):
            return None

    def close(self) -> None:
        if self.ctrl is not None:
            self.ctrl.close()
            self.ctrl = None
        if self.process is not None:
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()
            self.process = None
            self._log.close()

    def cleanup(self) -> None:
        self.close()
        shutil.rmtree(self.base, ignore_errors=True)


# --------------------------------------------------------------------------- session


@dataclass
class Ready:
    value: Any  # what the check cell passes to the check: normally a RemoteObject
    notes: list[str] = field(default_factory=list)
    landlock_abi: int = 0


def _rng_state() -> tuple:
    torch = sys.modules.get("torch")
    torch_state = torch.get_rng_state().numpy().tobytes() if torch is not None else None
    return (torch_state, np.random.get_state(), random.getstate())  # noqa: NPY002 (the legacy global stream is synced)


def _set_rng(state: Any) -> None:
    try:
        torch_state, numpy_state, python_state = state
        torch = sys.modules.get("torch")
        if torch is not None and torch_state is not None:
            torch.set_rng_state(torch.frombuffer(bytearray(torch_state), dtype=torch.uint8))
        if numpy_state is not None:
            name, keys, pos, has_gauss, cached = numpy_state
            np.random.set_state((name, keys.astype(np.uint32), pos, has_gauss, cached))  # noqa: NPY002
        if python_state is not None:
            version, internal, gauss = python_state
            random.setstate((version, tuple(internal), gauss))
    except (TypeError, ValueError, RuntimeError, AttributeError) as err:
        raise ProtocolError(f"the sandbox sent a bad random state: {err}") from None


class Session:
    """One sandboxed run of one exercise, from spawn to reap."""

    def __init__(
        self,
        zygote: Zygote,
        limits: Limits,
        read_roots: list[str],
        deadline: float,
        package: str | None = None,
    ):
        self.zygote = zygote
        self.limits = limits
        self.read_roots = read_roots
        self.deadline = deadline
        self.package = package
        self.copy_back = True  # False: arguments changed in place are reported, not copied
        self.mutations: list[str] = []
        self.sock: socket.socket | None = None
        self.pid: int | None = None
        self.stderr: Any = None  # the grader's own descriptor of the child's stderr
        self.delegations: set[str] = set()
        self.sent_grad_inputs: list[Any] = []
        self.status: int | None = None

    # ------------------------------------------------------------------ plumbing

    def start(self, spec: dict) -> Ready:
        self.sock, self.pid, self.stderr = self.zygote.spawn(
            self.limits, self.read_roots, self.package
        )
        self._send(spec)
        reply = self._receive()
        tag = reply[0]
        if tag == "ready":
            _, enc, notes, abi = reply
            return Ready(self._decode(enc), [str(n) for n in notes], int(abi))
        if tag == "checked":
            _, status, message, delegations = reply
            self.delegations |= {str(d) for d in delegations}
            return Ready(("checked", str(status), str(message)))
        if tag == "cell_error":
            _, module, name, message, where, special = reply
            self._raise_special(special, message)
            location = f" ({where})" if where else ""
            raise StudentCellError(f"your cell raised {name}: {message}{location}")
        if tag == "undefined":
            _, expression, detail = reply
            raise MissingDefinition(
                f"after running your cell, `{expression}` is not defined ({detail}). "
                "Keep the function's name and signature as given in the exercise."
            )
        if tag == "err":
            self._raise_error(reply)
        raise ProtocolError(f"unexpected reply {tag!r}")

    def _send(self, message: Any) -> None:
        if self.sock is None:
            raise GraderError("this sandbox session is already closed")
        try:
            payload = wire.dumps_trusted(message)
        except Exception as err:
            raise GraderError(
                f"the grader could not send the arguments to the sandbox ({err}); this "
                "exercise's check may need the in-sandbox mode (grading = 'sandbox')"
            ) from None
        try:
            wire.send(self.sock, payload)
        except OSError:
            self._died()

    def _receive(self) -> tuple:
        try:
            payload = wire.recv(self.sock, self.deadline)
        except TimeoutError:
            self.kill()
            raise SandboxTimeout(
                f"your code did not finish within {self.limits.timeout_s:g} s"
            ) from None
        except (EOFError, OSError):
            self._died()
        reply = wire.loads_data(payload)
        if type(reply) is not tuple or not reply or type(reply[0]) is not str:
            raise ProtocolError("malformed reply")
        return reply

    def _died(self):
        self.kill()
        tail = self._stderr_tail()
        if self.status is not None and os.WIFSIGNALED(self.status):
            if os.WTERMSIG(self.status) == signal.SIGXCPU:
                raise SandboxTimeout(describe_status(self.status))
        raise SandboxDied(describe_status(self.status, tail))

    def _stderr_tail(self, lines: int = 6) -> str:
        """The last lines the child wrote to stderr, read through the grader's descriptor."""
        if self.stderr is None:
            return ""
        try:
            size = os.fstat(self.stderr.fileno()).st_size
            data = os.pread(self.stderr.fileno(), 4000, max(0, size - 4000))
        except OSError:
            return ""
        text = data.decode("utf-8", "replace")
        return "\n".join(text.splitlines()[-lines:])

    def _raise_special(self, special: Any, message: str) -> None:
        if special == "memory":
            raise SandboxOutOfMemory(
                f"your code ran out of memory (the limit is {self.limits.memory_mb} MB)"
            )
        if special == "disk":
            raise SandboxDiskFull(
                f"your code filled its folder: a job may write {self.limits.disk_mb} MB in all "
                f"(each file at most {self.limits.file_mb} MB) ({message}). Write less, or "
                "delete the files you no longer need"
            )
        if special == "file":
            raise SandboxDiskFull(
                f"your code wrote more than {self.limits.file_mb} MB to one file (what it prints "
                f"counts too: stdout and stderr are files) ({message})"
            )
        if special == "exit":
            raise SandboxExit(f"your code called sys.exit() / raised SystemExit ({message})")

    def _raise_error(self, reply: tuple):
        try:
            _, module, name, message, where, special = reply
        except ValueError:
            raise ProtocolError("malformed error reply") from None
        self._raise_special(special, str(message))
        raise _remote_exception(str(module), str(name), str(message), str(where))

    def request(self, *message) -> Any:
        """Send one request and return the payload of its ``ok`` reply (or raise)."""
        self._send(message)
        reply = self._receive()
        if reply[0] == "ok":
            return reply[1:]
        if reply[0] == "err":
            self._raise_error(reply)
        raise ProtocolError(f"unexpected reply {reply[0]!r}")

    def kill(self) -> None:
        if self.pid is not None:
            self.status = self.zygote.reap(self.pid)
            self.pid = None

    def close(self) -> None:
        if self.sock is not None:
            if self.pid is not None:
                try:
                    wire.send(self.sock, wire.dumps_trusted(("bye",)))
                except OSError:
                    pass
            self.sock.close()
            self.sock = None
        self.kill()
        if self.stderr is not None:
            self.stderr.close()
            self.stderr = None

    def final_delegations(self) -> set[str]:
        (enc,) = self.request("delegations")
        value = self._decode(enc)
        self.delegations |= {str(d) for d in value}
        return self.delegations

    # ------------------------------------------------------------------ values

    def _remote(self, hid: int, type_name: str, is_callable: bool) -> RemoteObject:
        return RemoteObject(self, hid, type_name)

    def _decode(self, enc: Any, grad: bool = False) -> Any:
        slots: list[wire.GradSlot] = []
        value = wire.decode(enc, self._remote, slots)
        if not slots:
            return value
        torch = sys.modules["torch"]
        if grad and torch.is_grad_enabled() and self.sent_grad_inputs:
            inputs = list(self.sent_grad_inputs)
            bridged = _bridge(torch).apply(
                self, tuple(s.grad_id for s in slots), [s.tensor for s in slots], *inputs
            )
            if isinstance(bridged, torch.Tensor):
                bridged = (bridged,)
            filled = {id(s): t for s, t in zip(slots, bridged, strict=True)}
        else:
            filled = {id(s): s.tensor.requires_grad_(True) for s in slots}
        return wire.replace_slots(value, filled)

    def call(self, hid: int, args: tuple, kwargs: dict) -> Any:
        torch = sys.modules.get("torch")
        grad_enabled = bool(torch is not None and torch.is_grad_enabled())
        new_inputs = wire.iter_grad_tensors((args, kwargs))
        enc, syncs, rng, delegations = self.request(
            "call", hid, args, kwargs, grad_enabled, _rng_state()
        )
        self.sent_grad_inputs.extend(new_inputs)
        self.delegations |= {str(d) for d in delegations}
        _set_rng(wire.decode(rng))
        self._apply_syncs(syncs, args, kwargs)
        return self._decode(enc, grad=True)

    def _apply_syncs(self, syncs: Any, args: tuple, kwargs: dict) -> None:
        """Copy in-place changes back into the arguments, or only note them (``copy_back``)."""
        if type(syncs) is not list:
            raise ProtocolError("malformed sync list")
        if not self.copy_back:
            self.mutations += [_describe_position(item) for item in syncs]
            return
        for item in syncs:
            try:
                (where, index), kind, enc = item
                target = args[index] if where == "arg" else kwargs[index]
                _apply_state(kind, target, wire.decode(enc, self._remote))
            except ProtocolError:
                raise
            except Exception as err:
                raise ProtocolError(f"could not copy back a changed argument: {err}") from None

    def vjp(self, ids: tuple, grads: tuple, n_inputs: int) -> list:
        plain = [None if g is None else g.detach() for g in grads]
        (enc,) = self.request("vjp", list(ids), plain, n_inputs)
        got = wire.decode(enc)
        inputs = self.sent_grad_inputs[:n_inputs]
        if type(got) is not list or len(got) != len(inputs):
            raise ProtocolError("malformed gradients")
        result = []
        for g, x in zip(got, inputs, strict=True):
            if g is None:
                result.append(None)
                continue
            if tuple(g.shape) != tuple(x.shape):
                raise ProtocolError("a gradient has the wrong shape")
            result.append(g.to(x.dtype))
        return result


def _describe_position(item: Any) -> str:
    """``argument 2`` or ``argument 'batch'`` for one entry of a sync list."""
    try:
        (where, index), _kind, _enc = item
    except (TypeError, ValueError):
        raise ProtocolError("malformed sync entry") from None
    if where == "arg" and type(index) is int:
        return f"argument {index + 1}"
    return f"argument {str(index)[:40]!r}"


def _apply_state(kind: str, target: Any, new: Any) -> None:
    if kind == "nd":
        if isinstance(target, np.ndarray) and target.shape == new.shape and target.flags.writeable:
            np.copyto(target, new, casting="unsafe")
    elif kind == "t":
        import torch

        if isinstance(target, torch.Tensor) and tuple(target.shape) == tuple(new.shape):
            with torch.no_grad():
                target.copy_(new)
    elif kind == "mod":
        target.load_state_dict(new["state"])
        target.train(bool(new["training"]))
    elif kind == "opt":
        target.load_state_dict(new)
    elif kind == "npgen":
        target.bit_generator.state = new
    elif kind == "tgen":
        target.set_state(new)
    elif kind == "c":
        if isinstance(target, list):
            target[:] = list(new)
        elif isinstance(target, dict):
            target.clear()
            target.update(new)
        elif isinstance(target, set):
            target.clear()
            target.update(new)
    elif kind == "rec":
        _copy_record(target, new)


def _copy_record(target: Any, new: Any) -> None:
    """Copy the declared fields of a decoded record into the check's own object of its type."""
    entry = wire.record_entry(new)
    if entry is None or type(target) is not type(new):
        raise ProtocolError("a changed argument came back as something else")
    for name in entry.fields:
        if name in vars(new):
            object.__setattr__(target, name, vars(new)[name])


_BRIDGE = None


def _bridge(torch):
    """A torch.autograd.Function whose backward is computed in the sandbox."""
    global _BRIDGE
    if _BRIDGE is None:

        class RemoteGradient(torch.autograd.Function):
            @staticmethod
            def forward(ctx, session, ids, values, *inputs):
                ctx.session, ctx.ids, ctx.n_inputs = session, ids, len(inputs)
                return tuple(values)

            @staticmethod
            def backward(ctx, *grads):
                got = ctx.session.vjp(ctx.ids, grads, ctx.n_inputs)
                return (None, None, None, *got)

        _BRIDGE = RemoteGradient
    return _BRIDGE


class RemoteObject:
    """Stands for an object that lives in the sandbox (normally the student's function)."""

    __slots__ = ("_session", "_hid", "_type_name")

    def __init__(self, session: Session, hid: int, type_name: str):
        object.__setattr__(self, "_session", session)
        object.__setattr__(self, "_hid", hid)
        object.__setattr__(self, "_type_name", type_name)

    def __call__(self, *args, **kwargs):
        return self._session.call(self._hid, args, kwargs)

    def __getattr__(self, name: str):
        if name.startswith("__") and name.endswith("__"):
            raise AttributeError(name)
        (enc,) = self._session.request("getattr", self._hid, name)
        return self._session._decode(enc, grad=True)

    def __setattr__(self, name: str, value: Any) -> None:
        self._session.request("setattr", self._hid, name, value)

    def __getitem__(self, key):
        (enc,) = self._session.request("getitem", self._hid, key)
        return self._session._decode(enc, grad=True)

    def __iter__(self):
        (enc,) = self._session.request("iter", self._hid)
        return iter(self._session._decode(enc, grad=True))

    def _convert(self, kind: str):
        (enc,) = self._session.request("convert", self._hid, kind)
        return wire.decode(enc)

    def __len__(self) -> int:
        return int(self._convert("len"))

    def __float__(self) -> float:
        return float(self._convert("float"))

    def __int__(self) -> int:
        return int(self._convert("int"))

    def __index__(self) -> int:
        return int(self._convert("index"))

    def __bool__(self) -> bool:
        return bool(self._convert("bool"))

    def __str__(self) -> str:
        return str(self._convert("str"))

    def __array__(self, dtype=None, copy=None):
        (enc,) = self._session.request("asarray", self._hid)
        value = wire.decode(enc)
        if type(value) is not np.ndarray:
            raise TypeError(f"{self._type_name} from your notebook cannot be made an array")
        return value.astype(dtype) if dtype is not None else value

    def __repr__(self) -> str:
        return f"<{self._type_name} from your notebook>"

    def __reduce__(self):
        from minisac.grade.sandbox import sandbox_handle

        return (sandbox_handle, (self._hid,))


def deadline_left(deadline: float) -> float:
    return deadline - time.monotonic()
