"""The wire between the grader and a sandbox: length-prefixed messages on a Unix socket.

* Grader → sandbox messages are ordinary pickles: the sandbox trusts the grader.
* Sandbox → grader messages are *data only*. The sandbox encodes every answer into tagged
  tuples of builtin values (numbers, strings, bytes, lists); the grader unpickles them with an
  unpickler that refuses every global, then rebuilds arrays and tensors from raw bytes. Nothing a
  student's code sends can make the grader run code.

Encoded values (``enc``)::

    ("v", x)                               None, bool, int, float, complex, str, bytes
    ("list" | "tuple" | "set", [enc, ...])
    ("dict", [(enc_key, enc_value), ...])
    ("nd", dtype_str, shape, data)          a numpy array
    ("nps", dtype_str, data)                a numpy scalar
    ("t", dtype, shape, data, requires_grad, grad_id, is_parameter)   a torch tensor
    ("obj", module, qualname, [(name, enc), ...])    an instance of a minisac class, by state
    ("h", handle_id, type_name, is_callable)          anything else stays in the sandbox
"""

from __future__ import annotations

import builtins
import dataclasses
import io
import pickle
import re
import select
import struct
import sys
import time
from typing import Any

import numpy as np

__all__ = [
    "ProtocolError",
    "send",
    "recv",
    "dumps_trusted",
    "loads_data",
    "Encoder",
    "decode",
    "iter_grad_tensors",
]

_HEADER = struct.Struct(">Q")
MAX_MESSAGE = 256 * 1024 * 1024  # a sandbox answer larger than this is refused
_MAX_DEPTH = 64
_NUMPY_DTYPE = re.compile(r"[<>|=]?(b1|[biufc]\d{1,2}|[US]\d{1,6})")
_TORCH_DTYPES = {
    "float16": np.float16,
    "float32": np.float32,
    "float64": np.float64,
    "bfloat16": np.int16,  # carried as its raw 16-bit pattern
    "int8": np.int8,
    "int16": np.int16,
    "int32": np.int32,
    "int64": np.int64,
    "uint8": np.uint8,
    "bool": np.bool_,
    "complex64": np.complex64,
    "complex128": np.complex128,
}
_PRIMITIVES = (type(None), bool, int, float, complex, str, bytes)


class ProtocolError(BaseException):
    """The other side sent something that is not a valid message (or too much of it).

    A BaseException, like the other sandbox failures, so that a check's ``except Exception``
    cannot swallow it.
    """


# --------------------------------------------------------------------------- framing


def send(sock, payload: bytes) -> None:
    """Send one message (8-byte big-endian length, then the payload)."""
    sock.sendall(_HEADER.pack(len(payload)))
    sock.sendall(payload)


def _recv_exact(sock, n: int, deadline: float | None) -> bytes:
    buf = bytearray(n)
    view = memoryview(buf)
    got = 0
    while got < n:
        if deadline is not None:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise TimeoutError("no answer before the deadline")
            ready, _, _ = select.select([sock], [], [], remaining)
            if not ready:
                raise TimeoutError("no answer before the deadline")
        k = sock.recv_into(view[got:], n - got)
        if k == 0:
            raise EOFError("the other side closed the connection")
        got += k
    return bytes(buf)


def recv(sock, deadline: float | None = None, limit: int = MAX_MESSAGE) -> bytes:
    """Receive one message. Raises EOFError, TimeoutError or ProtocolError (too large)."""
    (n,) = _HEADER.unpack(_recv_exact(sock, _HEADER.size, deadline))
    if n > limit:
        raise ProtocolError(
            f"an answer of {n / 1e6:.0f} MB is over the limit of {limit / 1e6:.0f} MB "
            "(does your code return something huge?)"
        )
    return _recv_exact(sock, n, deadline)


# --------------------------------------------------------------------------- pickling


class _TrustedPickler(pickle.Pickler):
    """Pickles grader objects for the sandbox; a tensor in an autograd graph goes as a leaf."""

    def reducer_override(self, obj):
        torch = sys.modules.get("torch")
        if torch is not None and isinstance(obj, torch.Tensor):
            if obj.requires_grad and obj.grad_fn is not None:
                return (torch.Tensor.requires_grad_, (obj.detach(),))
        return NotImplemented


def dumps_trusted(obj: Any) -> bytes:
    buffer = io.BytesIO()
    _TrustedPickler(buffer, protocol=5).dump(obj)
    return buffer.getvalue()


class _DataOnlyUnpickler(pickle.Unpickler):
    _ALLOWED = frozenset({"complex", "set", "frozenset", "bytearray", "slice"})

    def find_class(self, module, name):
        if module == "builtins" and name in self._ALLOWED:
            return getattr(builtins, name)
        raise ProtocolError(f"the sandbox sent a forbidden object {module}.{name}")

    def persistent_load(self, pid):
        raise ProtocolError("the sandbox sent a persistent id")


def loads_data(payload: bytes) -> Any:
    """Unpickle data from the sandbox: builtin containers and scalars only."""
    try:
        return _DataOnlyUnpickler(io.BytesIO(payload)).load()
    except ProtocolError:
        raise
    except Exception as err:
        raise ProtocolError(f"the sandbox sent an unreadable message: {err}") from None


# --------------------------------------------------------------------------- encoding


def _trusted_class(cls: type) -> bool:
    module = getattr(cls, "__module__", "") or ""
    return (module == "minisac" or module.startswith("minisac.")) and not module.startswith(
        "minisac.grade"
    )


class Encoder:
    """Sandbox side: turns values into ``enc`` trees, keeping what cannot travel as handles."""

    def __init__(self) -> None:
        self.handles: dict[int, Any] = {}
        self.grad_outputs: list[Any] = []  # tensors (in the sandbox) that carry a graph
        self._next = 1
        self.track_grad = False

    def handle(self, obj: Any) -> int:
        hid = self._next
        self._next += 1
        self.handles[hid] = obj
        return hid

    def encode(self, obj: Any, depth: int = 0) -> tuple:
        if depth > _MAX_DEPTH:
            return self._as_handle(obj)
        kind = type(obj)
        if kind in _PRIMITIVES:
            return ("v", obj)
        if isinstance(obj, np.generic) and _NUMPY_DTYPE.fullmatch(obj.dtype.str):
            return ("nps", obj.dtype.str, obj.tobytes())
        if isinstance(obj, np.ndarray) and _NUMPY_DTYPE.fullmatch(obj.dtype.str):
            arr = np.ascontiguousarray(obj)
            return ("nd", arr.dtype.str, tuple(int(s) for s in arr.shape), arr.tobytes())
        torch = sys.modules.get("torch")
        if torch is not None and isinstance(obj, torch.Tensor):
            return self._encode_tensor(torch, obj)
        if isinstance(obj, (list, tuple, set, frozenset)):
            tag = "list" if isinstance(obj, list) else "tuple" if isinstance(obj, tuple) else "set"
            return (tag, [self.encode(x, depth + 1) for x in obj])
        if isinstance(obj, dict):
            return (
                "dict",
                [(self.encode(k, depth + 1), self.encode(v, depth + 1)) for k, v in obj.items()],
            )
        if _trusted_class(kind) and hasattr(obj, "__dict__") and not isinstance(obj, type):
            if torch is None or not isinstance(obj, torch.nn.Module):
                state = [(str(k), self.encode(v, depth + 1)) for k, v in vars(obj).items()]
                return ("obj", kind.__module__, kind.__qualname__, state)
        return self._as_handle(obj)

    def _as_handle(self, obj: Any) -> tuple:
        name = f"{type(obj).__module__}.{type(obj).__qualname__}"
        return ("h", self.handle(obj), name, callable(obj))

    def _encode_tensor(self, torch, tensor) -> tuple:
        dtype = str(tensor.dtype).removeprefix("torch.")
        if dtype not in _TORCH_DTYPES or tensor.layout != torch.strided:
            return self._as_handle(tensor)
        data = tensor.detach().cpu().contiguous()
        if dtype == "bfloat16":
            data = data.view(torch.int16)
        grad_id = None
        if tensor.requires_grad and self.track_grad:
            self.grad_outputs.append(tensor)
            grad_id = len(self.grad_outputs) - 1
        return (
            "t",
            dtype,
            tuple(int(s) for s in tensor.shape),
            data.numpy().tobytes(),
            bool(tensor.requires_grad),
            grad_id,
            isinstance(tensor, torch.nn.Parameter),
        )


# --------------------------------------------------------------------------- decoding


class GradSlot:
    """A tensor that carries an autograd graph in the sandbox (filled in by the session)."""

    __slots__ = ("tensor", "grad_id")

    def __init__(self, tensor, grad_id: int) -> None:
        self.tensor, self.grad_id = tensor, grad_id


def _shape(shape) -> tuple[int, ...]:
    if not isinstance(shape, tuple) or len(shape) > 32:
        raise ProtocolError("bad array shape")
    if not all(type(s) is int and 0 <= s < 2**40 for s in shape):
        raise ProtocolError("bad array shape")
    return shape


def _array(dtype_str, shape, data) -> np.ndarray:
    if type(dtype_str) is not str or not _NUMPY_DTYPE.fullmatch(dtype_str):
        raise ProtocolError(f"bad dtype {dtype_str!r}")
    if type(data) is not bytes:
        raise ProtocolError("bad array data")
    dtype = np.dtype(dtype_str)
    shape = _shape(shape)
    if int(np.prod(shape, dtype=np.int64)) * dtype.itemsize != len(data):
        raise ProtocolError("array data does not match its shape")
    return np.frombuffer(data, dtype=dtype).reshape(shape).copy()


def decode(enc: Any, remote=None, slots: list | None = None, depth: int = 0) -> Any:
    """Grader side: rebuild a value from its ``enc`` tree.

    Args:
        remote: called as ``remote(handle_id, type_name, is_callable)`` to make a proxy.
        slots: tensors with a sandbox-side graph are appended here as :class:`GradSlot`.
    """
    if depth > _MAX_DEPTH + 2 or type(enc) is not tuple or not enc or type(enc[0]) is not str:
        raise ProtocolError("malformed value")
    tag, rest = enc[0], enc[1:]
    try:
        if tag == "v":
            (value,) = rest
            if type(value) not in _PRIMITIVES:
                raise ProtocolError("malformed value")
            return value
        if tag in ("list", "tuple", "set"):
            (items,) = rest
            values = [decode(x, remote, slots, depth + 1) for x in items]
            return values if tag == "list" else tuple(values) if tag == "tuple" else set(values)
        if tag == "dict":
            (items,) = rest
            return {
                decode(k, remote, slots, depth + 1): decode(v, remote, slots, depth + 1)
                for k, v in items
            }
        if tag == "nd":
            return _array(*rest)
        if tag == "nps":
            dtype_str, data = rest
            return _array(dtype_str, (), data)[()]
        if tag == "t":
            return _decode_tensor(rest, slots)
        if tag == "obj":
            return _decode_object(rest, remote, slots, depth)
        if tag == "h":
            hid, type_name, is_callable = rest
            if type(hid) is not int or type(type_name) is not str:
                raise ProtocolError("malformed handle")
            if remote is None:
                raise ProtocolError("unexpected handle")
            return remote(hid, type_name[:200], bool(is_callable))
    except (ValueError, TypeError) as err:
        raise ProtocolError(f"malformed value: {err}") from None
    raise ProtocolError(f"unknown tag {tag!r}")


def _decode_tensor(rest, slots):
    import torch

    dtype, shape, data, requires_grad, grad_id, is_parameter = rest
    if dtype not in _TORCH_DTYPES:
        raise ProtocolError(f"bad tensor dtype {dtype!r}")
    arr = _array(np.dtype(_TORCH_DTYPES[dtype]).str, shape, data)
    tensor = torch.from_numpy(arr)
    if dtype == "bfloat16":
        tensor = tensor.view(torch.bfloat16)
    if is_parameter:
        tensor = torch.nn.Parameter(tensor, requires_grad=bool(requires_grad))
    if requires_grad and not is_parameter and tensor.is_floating_point():
        if grad_id is not None and slots is not None:
            if type(grad_id) is not int:
                raise ProtocolError("bad gradient id")
            slot = GradSlot(tensor, grad_id)
            slots.append(slot)
            return slot
        tensor.requires_grad_(True)
    return tensor


def _decode_object(rest, remote, slots, depth):
    import importlib

    module, qualname, state = rest
    if type(module) is not str or not (module == "minisac" or module.startswith("minisac.")):
        raise ProtocolError(f"objects of module {module!r} cannot be rebuilt")
    if module.startswith("minisac.grade") or type(qualname) is not str:
        raise ProtocolError("bad object")
    cls: Any = importlib.import_module(module)
    for part in qualname.split("."):
        cls = getattr(cls, part)
    if not isinstance(cls, type):
        raise ProtocolError(f"{module}.{qualname} is not a class")
    obj = cls.__new__(cls)
    obj.__dict__.update(
        {str(name): decode(value, remote, slots, depth + 1) for name, value in state}
    )
    return obj


def replace_slots(obj: Any, filled: dict[int, Any], depth: int = 0) -> Any:
    """Replace every :class:`GradSlot` in a decoded value by ``filled[id(slot)]``."""
    if depth > _MAX_DEPTH + 2:
        return obj
    if isinstance(obj, GradSlot):
        return filled[id(obj)]
    if type(obj) is list:
        return [replace_slots(x, filled, depth + 1) for x in obj]
    if type(obj) is tuple:
        return tuple(replace_slots(x, filled, depth + 1) for x in obj)
    if type(obj) is set:
        return {replace_slots(x, filled, depth + 1) for x in obj}
    if type(obj) is dict:
        return {k: replace_slots(v, filled, depth + 1) for k, v in obj.items()}
    if _trusted_class(type(obj)) and hasattr(obj, "__dict__"):
        for key, value in list(vars(obj).items()):
            obj.__dict__[key] = replace_slots(value, filled, depth + 1)
    return obj


# --------------------------------------------------------------------------- autograd


def iter_grad_tensors(root: Any) -> list:
    """The tensors that require grad inside an argument tree, in a fixed order, each once.

    Both sides call this on the same (pickled and unpickled) arguments, so the n-th tensor on
    one side is the copy of the n-th tensor on the other.
    """
    torch = sys.modules.get("torch")
    if torch is None:
        return []
    seen: set[int] = set()
    found: list = []

    def visit(x: Any, depth: int) -> None:
        if depth > 20:
            return
        if isinstance(x, torch.Tensor):
            if x.requires_grad and id(x) not in seen:
                seen.add(id(x))
                found.append(x)
        elif isinstance(x, torch.nn.Module):
            for p in x.parameters():
                visit(p, depth + 1)
        elif type(x) in (list, tuple) or isinstance(x, tuple):
            for v in x:
                visit(v, depth + 1)
        elif type(x) is dict:
            for v in x.values():
                visit(v, depth + 1)
        elif dataclasses.is_dataclass(x) and not isinstance(x, type):
            for f in dataclasses.fields(x):
                visit(getattr(x, f.name, None), depth + 1)

    visit(root, 0)
    return found
