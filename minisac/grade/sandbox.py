"""The sandbox: the only place where a student's code runs.

A *zygote* process is started once per grading worker (``python -I``, a minimal environment,
single-threaded BLAS), inside bubblewrap's namespaces where available (see
:mod:`minisac.grade.isolation`; as root it first switches to a uid of its own). It imports the
heavy libraries the notebooks use, but never minisac beyond ``minisac.grade``. For every
exercise the worker asks it to fork a child, which before running any student code:

1. becomes the leader of a new session and process group (the zygote kills the group, and
   inside bubblewrap every other process of its PID namespace, when the exercise ends);
2. gets stdin from /dev/null and stdout/stderr into unnamed files the grader opened;
3. gets a fresh work folder as HOME, TMPDIR and working directory, and an environment with no
   secrets;
4. gets resource limits: address space (``RLIMIT_AS``), CPU seconds (``RLIMIT_CPU``), file
   size, no core dumps, open files and processes (``RLIMIT_NPROC``);
5. imports minisac from the exercise's copy (:mod:`minisac.grade.stubs`), in which the
   exercise's references and every check are stubs;
6. drops every Linux capability, then enters a Landlock domain (see
   :mod:`minisac.grade.landlock`): it can read only Python, its packages, the exercise's copy
   of minisac and the system folders, and write only its work folder;
7. installs an audit hook (a layer with friendlier messages, not a boundary): no subprocesses,
   signals, sockets, limit changes, writes outside the work folder or reads outside the
   allowed folders; no ctypes while student code runs;
8. wraps the exercise's references (stubs by now) to record calls from the student's code.

The child then runs the instructor's setup cells and the student's cells (earlier graded cells
with a time budget, errors tolerated; the graded cell strictly), and serves requests from the
grader over its socket: call this function with these arguments, read this attribute,
back-propagate these gradients. No check runs here, and the expected answers never exist here:
the checks run in the grader and only send inputs in. See :mod:`minisac.grade.remote` for the
other end.
"""

from __future__ import annotations

import builtins
import contextlib
import errno
import functools
import hashlib
import importlib
import itertools
import json
import linecache
import os
import pickle
import random
import re
import resource
import shutil
import signal
import socket
import sys
import tempfile
import time
import traceback
import types
from typing import Any

from minisac.grade import landlock, wire

__all__ = ["zygote_main", "sandbox_handle", "base_read_roots", "warm_up_torch"]

_MINISAC_DIR = os.path.dirname(os.path.dirname(os.path.abspath(__file__))) + os.sep
STUDENT_FILE = "<student-cell"  # code objects compiled from a student's cell
SETUP_FILE = "<setup-cell"  # ... and from an instructor's setup cell
_SYSTEM_READ_ROOTS = (
    "/usr",
    "/lib",
    "/lib32",
    "/lib64",
    "/bin",
    "/sbin",
    "/etc",
    "/proc",
    "/sys",
    "/dev",
)
_MAX_ITEMS = 100_000
# Graded code never renders, and `import mujoco` with MUJOCO_GL=egl loads EGL, which fails in
# the sandbox (AttributeError: 'NoneType' object has no attribute 'eglQueryString', from
# gymnasium_robotics' import of the MuJoCo envs): mujoco is imported with its GL context off.
NO_RENDERING = "disable"

_RUNTIME: _Runtime | None = None


def sandbox_handle(hid: int) -> Any:
    """Unpickling hook: a proxy the grader sends back becomes the sandbox object it stands for."""
    if _RUNTIME is None:
        raise RuntimeError("no sandbox runtime")
    return _RUNTIME.encoder.handles[hid]


# =========================================================================== zygote


def base_read_roots() -> list[str]:
    """The folders every sandbox may read: Python, its packages, minisac, the system.

    Computed in the zygote, which runs ``python -I``: its ``sys.path`` has no current folder.
    """
    roots = {sys.prefix, sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix}
    roots.add(os.path.dirname(os.path.realpath(sys.executable)))
    skip = {os.getcwd()} if not sys.flags.isolated else set()
    for entry in sys.path:
        if entry and os.path.exists(entry) and os.path.abspath(entry) not in skip:
            roots.add(entry if os.path.isdir(entry) else os.path.dirname(entry))
    roots.add(_MINISAC_DIR.rstrip(os.sep))
    roots.update(_SYSTEM_READ_ROOTS)
    return sorted(os.path.realpath(r) for r in roots if os.path.exists(r))


def _preimport(modules: list[str]) -> None:
    os.environ.setdefault("MPLBACKEND", "Agg")
    for name in modules:
        with contextlib.suppress(BaseException):
            importlib.import_module(name)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)
        warm_up_torch()


def warm_up_torch() -> None:
    """Import what torch imports lazily on first use (seconds each time), once, here.

    The first backward with explicit gradients pulls in sympy, the first optimiser step
    ``torch._dynamo``; unpickling a module and an optimiser is what a proxied call does.
    """
    with contextlib.suppress(BaseException):
        import torch

        importlib.import_module("torch.fx.experimental.symbolic_shapes")
        layer = torch.nn.Linear(1, 1)
        optimizer = torch.optim.SGD(layer.parameters(), lr=0.1)
        layer(torch.zeros(1)).sum().backward()
        optimizer.step()
        pickle.loads(pickle.dumps((layer, optimizer)))


def _become(uid: int) -> None:
    """Give up root for ``uid`` (and as many gids): every capability goes with it."""
    os.setgroups([])
    os.setresgid(uid, uid, uid)
    os.setresuid(uid, uid, uid)


_SPARE_PROCESSES = 32  # tasks a child may start (threads included)


def _namespace_tasks() -> int:
    """Tasks (threads) of every process in this PID namespace, from /proc."""
    total = 0
    for name in os.listdir("/proc"):
        if name.isdigit():
            with contextlib.suppress(OSError):
                total += len(os.listdir(f"/proc/{name}/task"))
    return total


def _sweep() -> None:
    """Kill every process of this PID namespace except its init (1) and this zygote.

    Only used inside bubblewrap, where the namespace holds nothing but the sandbox: whatever an
    exercise started and left behind (``setsid`` included) dies before the next one runs.
    """
    me = os.getpid()
    for _ in range(50):
        others = [int(p) for p in os.listdir("/proc") if p.isdigit() and int(p) not in (1, me)]
        if not others:
            return
        for pid in others:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
        time.sleep(0.002)


def _spawn(ctrl: socket.socket, fds: list[int], command: dict, roots: list[str]) -> None:
    """The forked child: never returns."""
    code = 70
    try:
        ctrl.detach()
        code = _child(fds, command, roots)
    except BaseException:
        with contextlib.suppress(BaseException):
            traceback.print_exc()
    finally:
        with contextlib.suppress(BaseException):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)


def zygote_main(ctrl_fd: int, preimports: list[str], options: dict | None = None) -> None:
    """Serve ``spawn`` / ``reap`` requests from one grading worker until it goes away.

    ``options``: ``uid`` to switch to first (the grader runs as root), ``sweep`` to kill
    leftover processes after each exercise (only inside bubblewrap's PID namespace).
    """
    options = options or {}
    ctrl = socket.socket(fileno=ctrl_fd)
    if options.get("uid") is not None:
        _become(int(options["uid"]))
    _preimport(preimports)
    roots = base_read_roots()
    children: dict[int, str] = {}  # pid -> its work folder

    def reply(obj: dict) -> None:
        ctrl.send(json.dumps(obj).encode())

    while True:
        try:
            message, fds, _flags, _addr = socket.recv_fds(ctrl, 1 << 16, 8)
        except OSError:
            break
        if not message:
            break
        command = json.loads(message)
        if command["cmd"] == "info":
            reply({"roots": roots, "landlock": landlock.abi_version(), "pid": os.getpid()})
        elif command["cmd"] == "spawn":
            command["dir"] = tempfile.mkdtemp(prefix="job-")
            if command.get("nproc") == "namespace":  # everything here runs as our uid
                command["nproc"] = _namespace_tasks() + _SPARE_PROCESSES
            pid = os.fork()
            if pid == 0:
                _spawn(ctrl, fds, command, roots)
            for fd in fds:
                os.close(fd)
            children[pid] = command["dir"]
            reply({"pid": pid})
        elif command["cmd"] == "reap":
            pid, status = int(command["pid"]), None
            if pid in children:
                with contextlib.suppress(OSError):
                    os.killpg(pid, signal.SIGKILL)
                _, status = os.waitpid(pid, 0)
                if options.get("sweep"):
                    _sweep()
                shutil.rmtree(children.pop(pid), ignore_errors=True)
            reply({"status": status})
    for pid in children:
        with contextlib.suppress(OSError):
            os.killpg(pid, signal.SIGKILL)
            os.waitpid(pid, 0)


# =========================================================================== child


def _set_limits(command: dict) -> None:
    memory = int(command["memory_mb"]) * 1024 * 1024
    cpu = int(command["cpu_s"])
    file_size = int(command["file_mb"]) * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
    resource.setrlimit(resource.RLIMIT_CPU, (cpu, cpu + 2))
    resource.setrlimit(resource.RLIMIT_FSIZE, (file_size, file_size))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    with contextlib.suppress(ValueError, OSError):
        resource.setrlimit(resource.RLIMIT_NOFILE, (256, 256))
    if command.get("nproc") is not None:  # processes (threads) of this uid, all told
        nproc = int(command["nproc"])
        resource.setrlimit(resource.RLIMIT_NPROC, (nproc, nproc))


class _CopyFinder:
    """Finds ``minisac`` modules (other than ``minisac.grade``) in the exercise's copy only."""

    def __init__(self, root: str) -> None:
        self.root = root

    def find_spec(self, fullname: str, path=None, target=None):
        if fullname.split(".")[0] != "minisac" or fullname.startswith("minisac.grade"):
            return None
        from importlib.machinery import PathFinder

        folder = os.path.join(self.root, *fullname.split(".")[:-1])
        spec = PathFinder.find_spec(fullname, [folder])
        if spec is None:
            raise ModuleNotFoundError(f"No module named {fullname!r}", name=fullname)
        return spec


def _use_package_copy(root: str) -> None:
    """Import minisac (all but ``minisac.grade``) from ``root``: the exercise's stubbed copy."""
    for name in [n for n in sys.modules if n.startswith("minisac.")]:
        if not name.startswith("minisac.grade"):
            del sys.modules[name]
    sys.meta_path.insert(0, _CopyFinder(root))
    package = sys.modules.get("minisac")
    if package is not None:
        package.__path__ = [os.path.join(root, "minisac")]
    importlib.invalidate_caches()


def _child(fds: list[int], command: dict, roots: list[str]) -> int:
    rpc_fd, out_fd, err_fd = fds
    os.setsid()
    os.dup2(out_fd, 1)
    os.dup2(err_fd, 2)
    null = os.open(os.devnull, os.O_RDONLY)
    os.dup2(null, 0)
    os.closerange(3, rpc_fd)
    os.closerange(rpc_fd + 1, 1 << 16)
    sys.stdin = open(os.devnull)  # lives as long as the process

    job_dir = os.path.realpath(command["dir"])
    os.chdir(job_dir)
    keep = {k: os.environ[k] for k in ("PATH", "LANG", "LC_ALL") if k in os.environ}
    os.environ.clear()
    os.environ.update(keep)
    os.environ.update(
        HOME=job_dir,
        TMPDIR=job_dir,
        MPLCONFIGDIR=os.path.join(job_dir, ".matplotlib"),
        MPLBACKEND="Agg",
        MUJOCO_GL=NO_RENDERING,
        OMP_NUM_THREADS="1",
        MKL_NUM_THREADS="1",
        OPENBLAS_NUM_THREADS="1",
        NUMEXPR_NUM_THREADS="1",
        PYTHONHASHSEED="0",
    )
    tempfile.tempdir = job_dir
    sys.dont_write_bytecode = True
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a too-large file fails with EFBIG instead
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    _set_limits(command)

    read_roots = sorted(set(roots) | set(command.get("read_roots", [])))
    if command.get("package"):  # the real package (its references) is out of reach
        _use_package_copy(command["package"])
        read_roots = [r for r in read_roots if r != _MINISAC_DIR.rstrip(os.sep)]
        read_roots.append(command["package"])
    write_roots = [job_dir]
    abi = 0
    if os.geteuid() == 0:
        landlock.drop_capabilities()
    if command.get("landlock", True):
        abi = landlock.restrict(read_roots, [*write_roots, os.devnull])
    runtime = _Runtime(socket.socket(fileno=rpc_fd), job_dir, read_roots, abi)
    return runtime.run()


class _CellBudget(BaseException):
    """An earlier cell ran past its time budget."""


class _FakeIPython:
    """Enough of ``get_ipython()`` for cells with magics: they are ignored in grading."""

    def run_line_magic(self, *args, **kwargs):
        return None

    def run_cell_magic(self, *args, **kwargs):
        return None

    def system(self, *args, **kwargs):
        raise PermissionError("shell commands do not run in the grading sandbox")

    getoutput = system


_MAGIC = re.compile(r"^\s*[%!]", re.MULTILINE)
_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_APPEND | os.O_CREAT | os.O_TRUNC
_BLOCKED_EVENTS = frozenset(
    {
        "os.system",
        "os.exec",
        "os.posix_spawn",
        "os.spawn",
        "os.fork",
        "os.forkpty",
        "subprocess.Popen",
        "os.kill",
        "os.killpg",
        "signal.pthread_kill",
        "resource.setrlimit",
        "resource.prlimit",
        "socket.connect",
        "socket.bind",
        "os.startfile",
        "webbrowser.open",
    }
)
_WRITE_EVENTS = {
    "os.remove": (0,),
    "os.rmdir": (0,),
    "os.mkdir": (0,),
    "os.chmod": (0,),
    "os.chown": (0,),
    "os.truncate": (0,),
    "os.utime": (0,),
    "os.rename": (0, 1),
    "os.symlink": (1,),
    "os.link": (1,),
    "shutil.rmtree": (0,),
    "shutil.copyfile": (1,),
    "shutil.copytree": (1,),
    "shutil.move": (0, 1),
    "shutil.copymode": (1,),
    "shutil.copystat": (1,),
    "shutil.chown": (0,),
}
_READ_EVENTS = {
    "os.listdir": (0,),
    "os.scandir": (0,),
    "os.link": (0,),
    "shutil.copyfile": (0,),
    "shutil.copytree": (0,),
}


def _digest(data: bytes) -> bytes:
    return hashlib.blake2b(data, digest_size=16).digest()


class _Runtime:
    """Everything the child does after it is locked down."""

    def __init__(self, sock: socket.socket, job_dir: str, read_roots: list[str], abi: int):
        global _RUNTIME
        _RUNTIME = self
        self.sock = sock
        self.job_dir = job_dir
        self.read_roots = read_roots
        self.landlock_abi = abi
        self.encoder = wire.Encoder()
        self.encoder.track_grad = True
        self.student_depth = 0
        self.recording = 0
        self.notes: list[str] = []
        self.delegations: set[str] = set()
        self.forbidden: list[str] = []
        self.wrapped: set[str] = set()
        self.sources: dict[str, str] = {}
        self.grad_inputs: list[Any] = []
        self.namespace: dict[str, Any] = {}

    # ------------------------------------------------------------------ messages

    def send(self, message: tuple) -> None:
        try:
            payload = pickle.dumps(message, protocol=5)
        except Exception as err:  # a student's str subclass in a message, say
            payload = pickle.dumps(
                ("err", "builtins", "TypeError", f"cannot send: {err}", "", None)
            )
        wire.send(self.sock, payload)

    def error(self, exc: BaseException) -> tuple:
        special = None
        if isinstance(exc, MemoryError):
            special = "memory"
        elif isinstance(exc, SystemExit):
            special = "exit"
        elif isinstance(exc, _CellBudget):
            special = "budget"
        elif isinstance(exc, OSError) and exc.errno in (errno.ENOSPC, errno.EDQUOT):
            special = "disk"
        elif isinstance(exc, OSError) and exc.errno == errno.EFBIG:
            special = "file"
        try:
            message = str(exc)[:2000]
        except BaseException:
            message = "(the exception's message could not be read)"
        kind = type(exc)
        return (
            "err",
            str(kind.__module__),
            str(kind.__qualname__),
            message,
            self.where(exc),
            special,
        )

    def where(self, exc: BaseException) -> str:
        """``line N of your cell: <code>`` for the deepest frame in the student's code."""
        found = None
        if isinstance(exc, SyntaxError) and str(exc.filename or "").startswith(STUDENT_FILE):
            found = (exc.filename, exc.lineno or 0)
        tb = exc.__traceback__
        while tb is not None:
            filename = tb.tb_frame.f_code.co_filename
            if filename.startswith(STUDENT_FILE):
                found = (filename, tb.tb_lineno)
            tb = tb.tb_next
        if found is None:
            return ""
        lines = self.sources.get(found[0], "").splitlines()
        text = lines[found[1] - 1].strip() if 0 < found[1] <= len(lines) else ""
        return f"line {found[1]} of your cell" + (f": {text[:120]}" if text else "")

    # ------------------------------------------------------------------ guards

    @contextlib.contextmanager
    def as_student(self, record: bool = True):
        """Student code runs inside: no ctypes; calls to references are recorded if ``record``."""
        self.install_wrappers()
        self.student_depth += 1
        self.recording += int(record)
        try:
            yield
        finally:
            self.student_depth -= 1
            self.recording -= int(record)

    def install_audit_hook(self) -> None:
        readable = tuple(self.read_roots) + (self.job_dir,)
        writable = (self.job_dir,)

        def inside(path: str, roots: tuple[str, ...]) -> bool:
            return any(path == r or path.startswith(r.rstrip(os.sep) + os.sep) for r in roots)

        def check(path: Any, write: bool) -> None:
            if path is None or isinstance(path, int):
                return
            try:
                real = os.path.realpath(os.fsdecode(path))
            except (TypeError, ValueError):
                return
            if write and (real == os.devnull or inside(real, writable)):
                return
            if not write and inside(real, readable):
                return
            what = "writing to" if write else "reading"
            raise PermissionError(
                f"the grading sandbox does not allow {what} {real}; "
                f"your code may only use its temporary folder"
            )

        def hook(event: str, args: tuple) -> None:
            if event == "open":
                path, mode, flags = args
                write = bool(mode and any(c in mode for c in "wax+")) or bool(
                    isinstance(flags, int) and flags & _WRITE_FLAGS
                )
                check(path, write)
            elif event in _BLOCKED_EVENTS:
                raise PermissionError(f"the grading sandbox does not allow {event}")
            elif event.startswith("ctypes.") and self.student_depth:
                raise PermissionError("the grading sandbox does not allow ctypes in your code")
            else:
                for index in _WRITE_EVENTS.get(event, ()):
                    if index < len(args):
                        check(args[index], True)
                for index in _READ_EVENTS.get(event, ()):
                    if index < len(args):
                        check(args[index], False)

        sys.addaudithook(hook)

    def install_wrappers(self) -> None:
        """Wrap each forbidden reference whose module is loaded, to record calls from students."""
        for dotted in self.forbidden:
            if dotted in self.wrapped:
                continue
            owner, attr = _locate(dotted)
            if owner is None:
                continue
            original = getattr(owner, attr, None)
            if original is None:  # its module is still being imported: try again later
                continue
            self.wrapped.add(dotted)
            if isinstance(original, type) or not callable(original):
                continue
            wrapper = self._wrapper(original, dotted)
            with contextlib.suppress(AttributeError, TypeError):
                setattr(owner, attr, wrapper)
            root = dotted.split(".")[0]
            for name, module in list(sys.modules.items()):
                if module is None or name.split(".")[0] not in (root, "minisac"):
                    continue
                namespace = getattr(module, "__dict__", None)
                if not isinstance(namespace, dict) or name.startswith("minisac.grade"):
                    continue
                for key, value in list(namespace.items()):
                    if value is original:
                        namespace[key] = wrapper
            for key, value in list(self.namespace.items()):
                if value is original:
                    self.namespace[key] = wrapper

    def _wrapper(self, original, label: str):
        runtime = self

        def reference(*args, **kwargs):
            if runtime.recording:  # no caller is trusted: minisac's own code included
                runtime.delegations.add(label)
            return original(*args, **kwargs)

        functools.update_wrapper(reference, original)
        del reference.__wrapped__
        return reference

    # ------------------------------------------------------------------ cells

    def compile_cell(self, role: str, label: str, source: str):
        prefix = STUDENT_FILE if role in ("student", "target") else SETUP_FILE
        filename = f"{prefix}:{label}>"
        if _MAGIC.search(source):
            try:
                from IPython.core.inputtransformer2 import TransformerManager

                source = TransformerManager().transform_cell(source)
            except ImportError:
                pass
        self.sources[filename] = source
        linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
        return compile(source, filename, "exec")

    def run_cells(self, spec: dict) -> tuple | None:
        """Run the cells; return an error message for the graded cell, else None."""
        main = types.ModuleType("__main__")
        main.__dict__["get_ipython"] = _FakeIPython
        sys.modules["__main__"] = main
        self.namespace = main.__dict__
        budget = float(spec.get("cell_budget_s", 10.0))
        notes: list[str] = []
        for role, label, source in spec["cells"]:
            student = role in ("student", "target")
            if role == "target":
                try:
                    code = self.compile_cell(role, label, source)
                    with self.as_student():
                        exec(code, self.namespace)
                except BaseException as exc:
                    return ("cell_error", *self.error(exc)[1:])
                continue
            try:
                code = self.compile_cell(role, label, source)
                signal.signal(signal.SIGALRM, _raise_budget)
                signal.setitimer(signal.ITIMER_REAL, budget)
                try:
                    if student:
                        with self.as_student(record=False):
                            exec(code, self.namespace)
                    else:
                        exec(code, self.namespace)
                finally:
                    signal.setitimer(signal.ITIMER_REAL, 0)
            except BaseException as exc:
                notes.append(f"{'your' if student else 'setup'} cell {label}: {type(exc).__name__}")
        self.notes = notes
        return None

    # ------------------------------------------------------------------ main

    def run(self) -> int:
        spec = pickle.loads(wire.recv(self.sock))
        self.forbidden = list(spec.get("forbidden", []))
        original_import = builtins.__import__

        def import_and_wrap(*args, **kwargs):
            module = original_import(*args, **kwargs)
            if self.forbidden and len(self.wrapped) < len(self.forbidden):
                self.install_wrappers()
            return module

        builtins.__import__ = import_and_wrap
        self.install_wrappers()
        self.install_audit_hook()
        failure = self.run_cells(spec)
        if failure is not None:
            self.send(failure)
            return 0
        try:
            target = eval(spec["function"], self.namespace)
        except BaseException as exc:
            self.send(("undefined", spec["function"], f"{type(exc).__name__}: {exc}"))
            return 0
        self.send(("ready", self.encoder.encode(target), self.notes, self.landlock_abi))
        return self.serve()

    def serve(self) -> int:
        handlers = {
            "call": self.op_call,
            "getattr": self.op_getattr,
            "setattr": self.op_setattr,
            "getitem": self.op_getitem,
            "iter": self.op_iter,
            "asarray": self.op_asarray,
            "convert": self.op_convert,
            "vjp": self.op_vjp,
            "delegations": lambda: ("ok", ("list", [("v", d) for d in sorted(self.delegations)])),
        }
        while True:
            try:
                request = pickle.loads(wire.recv(self.sock))
            except EOFError:
                return 0
            if request[0] == "bye":
                return 0
            try:
                reply = handlers[request[0]](*request[1:])
            except BaseException as exc:
                reply = self.error(exc)
            self.send(reply)

    # ------------------------------------------------------------------ operations

    def get(self, hid: int) -> Any:
        return self.encoder.handles[hid]

    def op_call(self, hid, args, kwargs, grad_enabled, rng):
        target = self.get(hid)
        _set_rng(rng)
        before = [_fingerprint(x) for x in (*args, *kwargs.values())]
        self.grad_inputs.extend(wire.iter_grad_tensors((args, kwargs)))
        with self.as_student(), _grad_mode(grad_enabled):
            result = target(*args, **kwargs)
            encoded = self.encoder.encode(result)
        syncs = []
        positions = [("arg", i) for i in range(len(args))] + [("kw", k) for k in kwargs]
        for position, value, old in zip(positions, (*args, *kwargs.values()), before, strict=True):
            if old is not None and _fingerprint(value) != old:
                syncs.append((position, old[0], self.plain(_state(old[0], value))))
        rng_back = self.plain(_get_rng())
        return ("ok", encoded, syncs, rng_back, sorted(self.delegations))

    def plain(self, value: Any) -> tuple:
        """Encode without registering autograd outputs (states, gradients)."""
        self.encoder.track_grad = False
        try:
            return self.encoder.encode(value)
        finally:
            self.encoder.track_grad = True

    def op_getattr(self, hid, name):
        with self.as_student():
            return ("ok", self.encoder.encode(getattr(self.get(hid), name)))

    def op_setattr(self, hid, name, value):
        with self.as_student():
            setattr(self.get(hid), name, value)
        return ("ok", ("v", None))

    def op_getitem(self, hid, key):
        with self.as_student():
            return ("ok", self.encoder.encode(self.get(hid)[key]))

    def op_iter(self, hid):
        with self.as_student():
            items = list(itertools.islice(iter(self.get(hid)), _MAX_ITEMS + 1))
            if len(items) > _MAX_ITEMS:
                raise ValueError(f"more than {_MAX_ITEMS} items")
            return ("ok", self.encoder.encode(items))

    def op_asarray(self, hid):
        import numpy as np

        with self.as_student():
            return ("ok", self.plain(np.asarray(self.get(hid))))

    def op_convert(self, hid, kind):
        obj = self.get(hid)
        with self.as_student():
            if kind == "len":
                value = len(obj)
            elif kind == "float":
                value = float(obj)
            elif kind in ("int", "index"):
                value = obj.__index__() if kind == "index" else int(obj)
            elif kind == "bool":
                value = bool(obj)
            else:
                value = (str(obj) if kind == "str" else repr(obj))[:10_000]
        return ("ok", ("v", value if type(value) in (int, float, bool, str) else str(value)))

    def op_vjp(self, ids, grad_outputs, n_inputs):
        import torch

        outputs, grads = [], []
        for i, g in zip(ids, grad_outputs, strict=True):
            out = self.encoder.grad_outputs[i]
            if g is not None and out.requires_grad:
                outputs.append(out)
                grads.append(g.to(out.dtype))
        inputs = self.grad_inputs[:n_inputs]
        result: list[Any] = [None] * len(inputs)
        wanted = [k for k, x in enumerate(inputs) if x.requires_grad]
        if outputs and wanted:
            with self.as_student():
                got = torch.autograd.grad(
                    outputs,
                    [inputs[k] for k in wanted],
                    grads,
                    allow_unused=True,
                    retain_graph=True,
                )
            for k, g in zip(wanted, got, strict=True):
                result[k] = None if g is None else g.detach()
        return ("ok", self.plain(result))


def _raise_budget(signum, frame):
    raise _CellBudget("this cell ran past its time budget")


def _locate(dotted: str) -> tuple[Any, str]:
    """(owner, attribute) of a dotted name whose module is already imported, else (None, "")."""
    parts = dotted.split(".")
    for cut in range(len(parts) - 1, 0, -1):
        module = sys.modules.get(".".join(parts[:cut]))
        if module is None:
            continue
        owner: Any = module
        for part in parts[cut:-1]:
            owner = getattr(owner, part, None)
            if owner is None:
                return None, ""
        return owner, parts[-1]
    return None, ""


@contextlib.contextmanager
def _grad_mode(enabled: bool):
    torch = sys.modules.get("torch")
    if torch is None:
        yield
        return
    with torch.set_grad_enabled(enabled):
        yield


def _set_rng(rng) -> None:
    torch_state, numpy_state, python_state = rng
    torch = sys.modules.get("torch")
    if torch is not None and torch_state is not None:
        torch.set_rng_state(torch.frombuffer(bytearray(torch_state), dtype=torch.uint8))
    if numpy_state is not None and "numpy" in sys.modules:
        sys.modules["numpy"].random.set_state(numpy_state)
    if python_state is not None:
        random.setstate(python_state)


def _get_rng() -> tuple:
    torch = sys.modules.get("torch")
    torch_state = torch.get_rng_state().numpy().tobytes() if torch is not None else None
    numpy = sys.modules.get("numpy")
    numpy_state = numpy.random.get_state() if numpy is not None else None
    return (torch_state, numpy_state, random.getstate())


def _fingerprint(value: Any) -> tuple | None:
    """(kind, digest) of an argument that can be synchronised back after a call, else None."""
    numpy = sys.modules.get("numpy")
    torch = sys.modules.get("torch")
    try:
        if numpy is not None and isinstance(value, numpy.ndarray):
            return ("nd", _digest(numpy.ascontiguousarray(value).tobytes()))
        if numpy is not None and isinstance(value, numpy.random.Generator):
            return ("npgen", _digest(repr(value.bit_generator.state).encode()))
        if torch is not None:
            if isinstance(value, torch.Tensor):
                return ("t", _digest(_tensor_bytes(torch, value)))
            if isinstance(value, torch.nn.Module):
                parts = [_tensor_bytes(torch, v) for v in value.state_dict().values()]
                return ("mod", _digest(b"".join(parts) + bytes([value.training])))
            if isinstance(value, torch.optim.Optimizer):
                return ("opt", _digest(pickle.dumps(value.state_dict())))
            if isinstance(value, torch.Generator):
                return ("tgen", _digest(_tensor_bytes(torch, value.get_state())))
        if isinstance(value, (list, dict, set)):
            return ("c", _digest(pickle.dumps(value)))
        runtime = _RUNTIME
        if runtime is not None and runtime.encoder.registered(type(value)) is not None:
            return ("rec", _digest(pickle.dumps(vars(value))))
    except Exception:
        return None
    return None


def _tensor_bytes(torch, tensor) -> bytes:
    data = tensor.detach().cpu().contiguous()
    if data.dtype == torch.bfloat16:
        data = data.view(torch.int16)
    return data.numpy().tobytes() + str(tuple(data.shape)).encode()


def _state(kind: str, value: Any) -> Any:
    """The state of an argument to send back, by kind (see :func:`_fingerprint`)."""
    if kind in ("nd", "c"):
        return value
    if kind == "t":
        return value.detach()
    if kind == "mod":
        return {
            "state": {k: v.detach() for k, v in value.state_dict().items()},
            "training": value.training,
        }
    if kind == "opt":
        return value.state_dict()
    if kind == "npgen":
        return value.bit_generator.state
    if kind == "tgen":
        return value.get_state()
    return value  # "rec": a registered data type, sent by its declared fields
