"""Kernel-side half of the grader's wire: its source text is sent into the student's kernel.

Nothing here knows a case or an answer. The grader sends case *inputs* as JSON, this module
rebuilds them (numpy arrays included), calls the student's function and sends the result back
as JSON text in a display message of its own MIME type. Live objects never leave the kernel: an
object becomes a dict of plain data (its type name and public fields), so an ``__eq__`` that
always says True has nothing to work with on the grader's side.

The same functions are imported by the grader (``decode``/``encode`` are symmetric), so the
format is defined once.
"""

import base64
import dataclasses
import json
import math
import sys
import time
import traceback
import zlib

MIME = "text/x-q1course-result"
MAX_RESULT_CHARS = (
    8_000_000  # of JSON text; a 640x480x3 image is 0.9 MB raw (less, compressed, in base64)
)
MAX_ARRAY_BYTES = 64 << 20
"""Largest array (raw bytes) either side decodes: far above any case (a 640x480 depth image in
float64 is 2.5 MB), far below what would hurt the grader."""


def encode(value, _depth=0):
    """``value`` as JSON-ready plain data (arrays, dataclasses and named tuples tagged)."""
    if _depth > 20:
        raise ValueError("result nested more than 20 levels deep")
    np = sys.modules.get("numpy")
    if value is None or type(value) in (bool, str, int):
        return value
    if type(value) is float:
        return value if math.isfinite(value) else {"__float__": repr(value)}
    if np is not None and isinstance(value, np.ndarray):
        if value.dtype.kind not in "biuf":
            raise TypeError(f"array of dtype {value.dtype} cannot be graded")
        raw = value.tobytes(order="C")
        return {
            "__ndarray__": {
                "dtype": value.dtype.str,
                "shape": list(value.shape),
                "data": base64.b64encode(zlib.compress(raw, 1)).decode("ascii"),
            }
        }
    if np is not None and isinstance(value, np.generic):
        item = value.item()
        return {"__npscalar__": value.dtype.str, "value": encode(item, _depth + 1)}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {
            f.name: encode(getattr(value, f.name), _depth + 1) for f in dataclasses.fields(value)
        }
        return {"__object__": type(value).__name__, "fields": fields}
    if isinstance(value, tuple) and hasattr(type(value), "_fields"):
        fields = {name: encode(getattr(value, name), _depth + 1) for name in type(value)._fields}
        return {"__object__": type(value).__name__, "fields": fields}
    if type(value) in (list, tuple):
        return [encode(item, _depth + 1) for item in value]
    if type(value) is dict and all(type(key) is str for key in value):
        return {"__dict__": {key: encode(item, _depth + 1) for key, item in value.items()}}
    # Anything else (including int/float/list subclasses that might override __eq__) is only named.
    return {"__object__": type(value).__name__, "fields": None}


_LIVE = {"Target": "q1course.vision", "Twist": "q1course.controller"}
"""Message types rebuilt as real objects for the student's code (kernel side only)."""


def decode(data, live=False):
    """Inverse of :func:`encode`: plain data back to numbers, lists, arrays and tagged dicts.

    With ``live`` (the kernel decoding the grader's inputs), a tagged ``Target`` or ``Twist``
    becomes the q1course dataclass, so the student's code can read ``target.x``; the grader
    decodes results with ``live=False`` and so only ever holds plain data.
    """
    if isinstance(data, list):
        return [decode(item, live) for item in data]
    if not isinstance(data, dict):
        return data
    if "__ndarray__" in data:
        import numpy as np

        spec = data["__ndarray__"]
        dtype, shape = np.dtype(spec["dtype"]), spec["shape"]
        if dtype.kind not in "biuf" or not isinstance(shape, list):
            raise ValueError(f"array of dtype {dtype} or shape {shape!r} cannot be graded")
        if not all(type(n) is int and n >= 0 for n in shape) or len(shape) > 8:
            raise ValueError(f"array shape {shape!r} is not a list of sizes")
        size = dtype.itemsize * math.prod(shape)
        if size > MAX_ARRAY_BYTES:
            raise ValueError(f"array of {size:,} bytes is larger than {MAX_ARRAY_BYTES:,}")
        # The size is known before anything is inflated: a few compressed bytes may not become
        # a gigabyte (a zip bomb), and what does not fit the declared shape is refused.
        inflate = zlib.decompressobj()
        try:  # max_length 0 would mean "no limit": ask for one byte more than an empty array
            raw = inflate.decompress(base64.b64decode(spec["data"], validate=True), size or 1)
        except zlib.error:
            raise ValueError("array data is not zlib-compressed") from None
        if len(raw) != size or inflate.unconsumed_tail or not inflate.eof or inflate.unused_data:
            raise ValueError("array data does not match its dtype and shape")
        return np.frombuffer(raw, dtype=dtype).reshape(shape).copy()
    if "__float__" in data:
        return float(data["__float__"])
    if "__npscalar__" in data:
        return decode(data["value"], live)
    if "__dict__" in data:
        return {key: decode(item, live) for key, item in data["__dict__"].items()}
    if "__object__" in data:
        fields = data.get("fields")
        fields = None if fields is None else {k: decode(v, live) for k, v in fields.items()}
        if live and data["__object__"] in _LIVE and fields is not None:
            import importlib

            return getattr(importlib.import_module(_LIVE[data["__object__"]]), data["__object__"])(
                **fields
            )
        return {"__object__": data["__object__"], "fields": fields}
    raise ValueError(f"unknown tagged value with keys {sorted(data)}")


# The fixed sentences a failed call reports; the grader repeats these whole (kernel._reported).
NOT_WRITTEN = "not written yet (raises NotImplementedError)"
NOT_DEFINED = "`{name}` is not defined in the notebook"
NOT_CALLABLE = "`{name}` is a {kind}, not a function"
UNREADABLE = "returned a value the grader cannot read as data"


def _user_ns():
    return get_ipython().user_ns  # noqa: F821 - defined inside IPython kernels


def _target(name):
    """The student's callable ``name``, or a ``missing`` payload explaining why there is none."""
    namespace = _user_ns()
    if name not in namespace:
        return None, {"status": "missing", "reason": NOT_DEFINED.format(name=name)}
    target = namespace[name]
    if not callable(target):
        return None, {
            "status": "missing",
            "reason": NOT_CALLABLE.format(name=name, kind=type(target).__name__),
        }
    return target, None


def _invoke(target, args, keep=None):
    """Call ``target(*args)`` on decoded JSON ``args``; the reply (status, value or reason)."""
    started = time.perf_counter()
    try:
        args = [decode(arg, live=True) for arg in args]
        value = target(*args)
        if keep is not None:
            _user_ns()[keep] = value
            value = None
    except (
        BaseException
    ) as error:  # SystemExit and KeyboardInterrupt too: they break only this task
        frames = traceback.extract_tb(error.__traceback__)
        where = f" (line {frames[-1].lineno})" if frames else ""
        if isinstance(error, NotImplementedError):
            reason = NOT_WRITTEN
        else:
            message = str(error)[:200]
            reason = f"raised {type(error).__name__}{': ' + message if message else ''}{where}"
        payload = {"status": "error", "reason": reason}
    else:
        try:
            payload = {"status": "ok", "value": encode(value)}
        except (TypeError, ValueError) as error:
            payload = {
                "status": "error",
                "reason": f"{UNREADABLE} ({error})",
            }
    payload["seconds"] = time.perf_counter() - started
    return payload


def _text(payload):
    text = json.dumps(payload, allow_nan=False)
    if len(text) > MAX_RESULT_CHARS:
        text = json.dumps(
            {"status": "error", "reason": f"result too large ({len(text):,} characters of JSON)"}
        )
    return text


def call(name, args_json, instantiate=False):
    """Call the student's ``name(*args)`` (or ``name()`` then keep it, if ``instantiate``)."""
    from IPython.display import publish_display_data

    target, payload = _target(name)
    if target is not None:
        payload = _invoke(
            target, json.loads(args_json), "__q1grade_instance__" if instantiate else None
        )
    publish_display_data({MIME: _text(payload)})


def serve(name, path):
    """Answer calls of ``name(*args)`` coming as JSON lines on the Unix socket ``path``, in turn."""
    import socket

    target, missing = _target(name)
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as connection:
        connection.connect(path)
        channel = connection.makefile("rwb")
        try:
            for line in channel:
                payload = missing or _invoke(target, json.loads(line))
                channel.write(_text(payload).encode() + b"\n")
                channel.flush()
        except (OSError, ValueError):  # the grader closed the socket: the calls are over
            pass
