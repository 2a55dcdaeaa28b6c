"""A student's notebook in a fresh kernel, and calls into it that bring back only JSON.

:class:`Session` starts a kernel (nbclient) in the submission's working copy, runs the notebook's
code cells with a time limit each, then loads :mod:`.prelude` and calls the student's functions
on case inputs. The kernel is the grader's own interpreter (``sys.executable``), inside the
:mod:`.sandbox` unless grading runs with ``--no-sandbox``. A cell that kills or wedges the kernel
is skipped on a fresh kernel (it costs what it breaks, not the whole notebook); a graded call that
does the same costs its task, and the kernel is rebuilt for the next one.
"""

import contextlib
import json
import math
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time

import nbformat
import zmq
from jupyter_client.kernelspec import KernelSpec
from jupyter_client.manager import AsyncKernelManager
from jupyter_core.utils import run_sync
from nbclient import NotebookClient
from nbclient.exceptions import DeadKernelError

from . import edition, prelude, sandbox

_TIMEOUT = "Q1GradeTimeout"
_PRELUDE = open(prelude.__file__, encoding="utf-8").read()
_NO_EXIT = (
    "def _q1grade_no_exit():\n"
    "    raise SystemExit('exit() would stop the kernel; the grader keeps it')\n"
    "get_ipython().ask_exit = _q1grade_no_exit\ndel _q1grade_no_exit"
)
MAX_CELL_OUTPUT_CHARS = 1_000_000  # characters a student cell may print before the rest is dropped


MAX_MESSAGE_BYTES = 64 << 20
"""Largest message the grader takes from the kernel (8 times the largest result): zmq drops the
connection on anything larger before it is in the grader's memory (a 300 MB exception message),
and that notebook loses the outputs in flight; smaller ones are counted by :class:`_Client`."""


def _size(content):
    """Characters of one output message: its text, every MIME bundle, and an error's fields."""
    data = content.get("data", {})
    size = len(str(content.get("text", ""))) + sum(len(str(v)) for v in data.values())
    size += len(str(content.get("ename", ""))) + len(str(content.get("evalue", "")))
    return size + sum(len(str(line)) for line in content.get("traceback", []) or [])


class _Client(NotebookClient):
    """nbclient with a per-cell output budget, so megabytes of prints cannot swamp the grader.

    Every output counts, errors (their message and traceback) included. A message carrying the
    grader's result type counts against a budget of its own: one per call, at most
    :data:`prelude.MAX_RESULT_CHARS`; a second one, or a larger one, floods the cell.
    """

    def output(self, outs, msg, display_id, cell_index):
        content = msg.get("content", {})
        size = _size(content)
        if prelude.MIME in content.get("data", {}):
            self.results += 1
            if self.results > 1 or size > prelude.MAX_RESULT_CHARS + 1000:
                self.flooded = True
                return None
            return super().output(outs, msg, display_id, cell_index)
        self.cell_bytes += size
        if self.cell_bytes > MAX_CELL_OUTPUT_CHARS:
            self.flooded = True
            return None
        return super().output(outs, msg, display_id, cell_index)


class KernelDidNotStart(RuntimeError):
    """The kernel's process did not come up (the machine's fault, not the notebook's)."""


class _KernelManager(AsyncKernelManager):
    """The grader's interpreter as the kernel, wrapped in the sandbox's command if there is one."""

    jail = None  # a callable: kernel argv -> sandboxed argv, or None (--no-sandbox)

    def format_kernel_cmd(self, extra_arguments=None):
        command = super().format_kernel_cmd(extra_arguments)
        return self.jail(command) if self.jail else command

    def client(self, **kwargs):
        kc = super().client(**kwargs)
        # A default of the client's own context, so it holds for every socket it opens later.
        kc.context.setsockopt(zmq.MAXMSGSIZE, MAX_MESSAGE_BYTES)
        return kc

    def write_connection_file(self, **kwargs):
        super().write_connection_file(**kwargs)
        sandbox.hand_over(self.connection_file)


_SPEC = dict(
    argv=[sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
    display_name="Python 3 (q1course grader)",
    language="python",
    # an interrupt_request message, not SIGINT: a signal to bwrap would not reach the kernel
    interrupt_mode="message",
    env={},
    metadata={},
)


def _env():
    env = dict(os.environ)
    env.update(MPLBACKEND="Agg", PYTHONHASHSEED="0", PYTHONDONTWRITEBYTECODE="1")
    env.pop("JPY_PARENT_PID", None)
    return env


class Session:
    """One submitted notebook running in its own kernel.

    Parameters
    ----------
    notebook : nbformat.NotebookNode
    workdir : path
        The kernel's working directory (the submission's working copy).
    cell_timeout, call_timeout : float
        Seconds a notebook cell, and a graded call, may take.
    deadline : float
        ``time.monotonic()`` after which nothing more is run for this notebook.
    jail : dict, optional
        ``edition`` (folder) and ``limits`` (:class:`sandbox.Limits`): run the kernel in the
        sandbox with that student edition of q1course. None: unsandboxed (``--no-sandbox``).
    """

    def __init__(self, notebook, workdir, cell_timeout, call_timeout, deadline, jail=None):
        self.notebook = notebook
        self.workdir = str(workdir)
        self.cell_timeout = cell_timeout
        self.call_timeout = call_timeout
        self.deadline = deadline
        self.jail = jail
        self.skip = set()
        self.notes = []
        self.client = None
        # One cgroup for every kernel this session starts: a memory and a process limit for the
        # whole sandbox (where the machine allows it; see sandbox.Cgroup).
        self._cgroup = sandbox.Cgroup(jail["limits"]) if jail else None
        self._sockets = tempfile.mkdtemp(prefix="q1grade-ipc-")
        os.chmod(self._sockets, 0o755)
        self._log = (
            tempfile.TemporaryFile()
        )  # the kernel's stdout and stderr: never the batch's channel

    def __call__(self, name, args, timeout=None, instantiate=False):
        return self.call(name, args, timeout, instantiate)

    # -- kernel lifetime -------------------------------------------------------------------
    def _wrap(self, command):
        from .edition import package_dir

        return self._cgroup.prefix() + sandbox.command(
            command,
            work=self.workdir,
            sockets=self._sockets,
            edition=self.jail["edition"],
            package_dir=package_dir(),
            limits=self.jail["limits"],
        )

    def launch(self):
        """Start the kernel's process; it boots while the caller does other work (see start)."""
        scratch = nbformat.v4.new_notebook(
            metadata={
                "kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}
            }
        )
        self.client = _Client(
            scratch,
            allow_errors=True,
            interrupt_on_timeout=True,
            kernel_name="python3",
            error_on_timeout={"ename": _TIMEOUT, "evalue": "time limit", "traceback": []},
            timeout_func=lambda cell: cell.metadata.get("q1_timeout"),
            record_timing=False,
            iopub_timeout=2,
            shutdown_kernel="immediate",
            kernel_manager_class=_KernelManager,
            startup_timeout=60,
        )
        self.client.cell_bytes, self.client.results, self.client.flooded = 0, 0, False
        self.client.on_cell_executed = self._remember_reply
        km = self.client.km = self.client.create_kernel_manager()
        km._kernel_spec = KernelSpec(**_SPEC)
        km.jail = self._wrap if self.jail else None
        # Local sockets, outside the student's working directory: no TCP port (and none to reach
        # from the sandbox, which has no network); the folder is bound into the sandbox.
        km.transport = "ipc"
        km.ip = os.path.join(self._sockets, "kernel")
        km.connection_file = os.path.join(self._sockets, "kernel.json")
        sandbox.hand_over(self._sockets, self.workdir)
        self._log.seek(0)
        self._log.truncate()
        try:
            self.client.start_new_kernel(
                cwd=self._sockets if self.jail else self.workdir,
                env=_env(),
                stdin=subprocess.DEVNULL,
                stdout=self._log,
                stderr=self._log,
            )
        except Exception as error:
            raise self._failed(error) from None
        self._connected = False

    def _connect(self):
        """Wait until the launched kernel answers."""
        try:
            self.client.start_new_kernel_client()
        except Exception as error:
            raise self._failed(error) from None
        self._connected = True

    def _failed(self, error):
        """The error for a kernel that did not start, with the last line it printed."""
        self._log.seek(0)
        said = self._log.read().decode("utf-8", "replace").strip().splitlines()
        last = f": {said[-1][:200]}" if said else ""
        return KernelDidNotStart(f"the kernel did not start ({type(error).__name__}{last})")

    def _remember_reply(self, cell, cell_index, execute_reply):
        self._reply = (execute_reply or {}).get("content", {})

    def close(self):
        if self.client is not None and self.client.km is not None:
            try:
                self.client._cleanup_kernel()
            except Exception:  # the kernel may already be gone; nothing left to clean
                pass
        self.client = None

    def dispose(self):
        """Close the kernel and remove its socket directory."""
        self.close()
        if self._cgroup is not None:
            self._cgroup.remove()
        self._log.close()
        shutil.rmtree(self._sockets, ignore_errors=True)

    def remaining(self):
        return self.deadline - time.monotonic()

    # -- running code ----------------------------------------------------------------------
    def _execute(self, source, timeout):
        """Run ``source``; return (status, cell), status ok / error / timeout / died / flooded."""
        cell = nbformat.v4.new_code_cell(source)
        cell.metadata["q1_timeout"] = max(1, math.ceil(min(timeout, max(self.remaining(), 1))))
        self.client.nb.cells.append(cell)
        self.client.cell_bytes, self.client.results, self.client.flooded = 0, 0, False
        self._reply = {}
        try:
            cell = self.client.execute_cell(
                cell, len(self.client.nb.cells) - 1, store_history=False
            )
        except DeadKernelError:
            return "died", cell
        finally:
            self.client.nb.cells = []  # keep nothing of past cells in memory
        errors = [o for o in cell.outputs if o.get("output_type") == "error"]
        if self._reply.get("ename") == _TIMEOUT:  # nbclient's stand-in reply after interrupting
            return "timeout", cell
        if self.client.flooded:
            return "flooded", cell
        return ("error" if errors else "ok"), cell

    def _responsive(self, wait=3):
        """After a timeout: does the kernel answer within ``wait`` s (was the interrupt heard)?"""
        try:
            status, _ = self._execute("pass", wait)
        except Exception:
            return False
        return status == "ok"

    def start(self):
        """Start the kernel (unless :meth:`launch` did) and run the notebook's cells; the notes."""
        for attempt in range(4):
            if attempt or self.client is None:  # else launch() was called: the kernel is booting
                self.launch()
            self._connect()
            if self.jail:
                sandbox.lock(self._sockets)
                self._execute(sandbox.SUBMISSION_COPY, 30)
            # exit() in a cell would stop the kernel a moment later, in the middle of grading:
            # make it end only its cell, like sys.exit().
            self._execute(_NO_EXIT, 10)
            culprit = self._run_cells()
            if culprit is None:
                break
            self.skip.add(culprit)
            self.close()
        else:
            raise RuntimeError("the notebook kept killing its kernel")
        status, _ = self._execute(
            "__q1grade__ = {}\n"
            f"exec(compile({_PRELUDE!r}, '<q1course-grader>', 'exec'), __q1grade__)",
            30,
        )
        if status != "ok":
            raise RuntimeError(f"the grader's helper could not be loaded in the kernel ({status})")
        return self.notes

    def _run_cells(self):
        """Run the code cells not skipped; the index of one that killed or wedged the kernel."""
        for index, cell in enumerate(self.notebook.cells):
            if cell.cell_type != "code" or index in self.skip or _is_selfcheck(cell):
                continue
            if self.remaining() <= 0:
                self.notes.append(f"the notebook's time limit ran out before cell {index + 1}")
                return None
            status, _ = self._execute(cell.source, self.cell_timeout)
            if status == "died":
                self.notes.append(f"cell {index + 1} crashed the kernel; it was skipped")
                return index
            if status == "timeout":
                if not self._responsive():
                    self.notes.append(
                        f"cell {index + 1} ran past {self.cell_timeout:g} s and ignored the "
                        "interrupt;"
                        " it was skipped"
                    )
                    return index
                self.notes.append(
                    f"cell {index + 1} ran past {self.cell_timeout:g} s and was interrupted"
                )
            elif status == "flooded":
                self.notes.append(
                    f"cell {index + 1} printed more than {MAX_CELL_OUTPUT_CHARS:,} characters; "
                    "the rest was dropped"
                )
        return None

    def call(self, name, args, timeout=None, instantiate=False):
        """Call the student's ``name(*args)`` in the kernel.

        Returns
        -------
        (status, value)
            ``("ok", plain data)``, or a status among ``error``, ``missing``, ``timeout``, ``died``
            with a reason as the value.
        """
        timeout = timeout or self.call_timeout
        if self.remaining() <= 0:
            return "timeout", "the notebook's time limit ran out"
        if self.client is None:  # an earlier restart failed: try once more
            try:
                self.start()
            except Exception as error:
                self.close()
                return "died", f"the kernel could not be restarted ({error})"
        args_json = json.dumps([prelude.encode(arg) for arg in args])
        source = f"__q1grade__['call']({name!r}, {args_json!r}, {bool(instantiate)})"
        status, cell = self._execute(source, timeout)
        if status == "died":
            self._restart()
            return "died", "the kernel crashed during the call"
        if status == "timeout":
            if not self._responsive():
                self._restart()
            return "timeout", f"took longer than {timeout:g} s"
        if status == "flooded":
            return (
                "error",
                f"printed more than {MAX_CELL_OUTPUT_CHARS:,} characters while being called",
            )
        return _result(cell)

    @contextlib.contextmanager
    def stream(self, name, timeout=None):
        """Many calls of ``name(*args)`` in a row over a socket, without a notebook cell each.

        Yields a function ``call(args) -> (status, value)`` like :meth:`call`'s result. The kernel
        runs one cell that answers call after call until the socket closes (lesson 04 asks a
        controller for a command 150 times per episode). A call that times out or kills the kernel
        ends the stream: later calls return that status without running.
        """
        timeout = timeout or self.call_timeout
        path = os.path.join(self._sockets, "calls.sock")
        server = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        server.bind(path)
        os.chmod(path, 0o777)  # the sandbox's user connects to it
        server.listen(1)
        server.settimeout(max(1.0, min(30.0, self.remaining())))
        broken = None
        connection = channel = None
        try:
            self.client.kc.execute(f"__q1grade__['serve']({name!r}, {path!r})", store_history=False)
            try:
                connection, _ = server.accept()
            except OSError:
                broken = ("error", "the kernel did not take the calls (it may have crashed)")
            channel = connection.makefile("rwb") if connection else None

            def call(args):
                nonlocal broken
                if broken:
                    return broken
                if self.remaining() <= 0:
                    return "timeout", "the notebook's time limit ran out"
                connection.settimeout(max(0.1, min(timeout, self.remaining())))
                try:
                    channel.write(
                        json.dumps([prelude.encode(arg) for arg in args]).encode() + b"\n"
                    )
                    channel.flush()
                    line = channel.readline(prelude.MAX_RESULT_CHARS + 2)
                except TimeoutError:
                    broken = ("timeout", f"took longer than {timeout:g} s")
                    return broken
                except OSError:
                    line = b""
                if not line:
                    broken = ("died", "the kernel crashed during the call")
                    return broken
                return _decoded(line)

            yield call
        finally:
            if connection is not None:  # the file object too: the socket closes with its last user
                channel.close()
                connection.close()
            server.close()
            with contextlib.suppress(OSError):
                os.unlink(path)
            if self.client is not None:
                # The serving cell ends when the socket closes; a call still running is interrupted,
                # and a kernel that does not come back is rebuilt.
                if broken:
                    with contextlib.suppress(Exception):
                        run_sync(self.client.km.interrupt_kernel)()
                if not self._responsive(wait=3):
                    self._restart()

    def _restart(self):
        self.close()
        self.notes.append("the kernel was restarted after a graded call broke it")
        if self.remaining() > 0:
            try:
                self.start()
            except Exception as error:  # the next call tries again, and reports it
                self.close()
                self.notes.append(f"restarting the kernel failed ({type(error).__name__}: {error})")


def _is_selfcheck(cell):
    """Self-check cells are for the student; the grader has its own cases and skips them."""
    return bool(cell.metadata.get("q1course", {}).get("selfcheck"))


def _result(cell):
    texts = [
        o["data"][prelude.MIME]
        for o in cell.outputs
        if o.get("output_type") == "display_data" and prelude.MIME in o.get("data", {})
    ]
    if not texts:
        errors = [o for o in cell.outputs if o.get("output_type") == "error"]
        detail = f" ({errors[-1].get('ename')})" if errors else ""
        return "error", f"no result came back from the kernel{detail}"
    return _decoded(texts[-1])


_NAME = r"[A-Za-z_][A-Za-z0-9_.]{0,80}"
_LINE = r"( \(line [0-9]{1,6}\))?"


def _sentence(template):
    """A regex for a ``str.format`` sentence whose fields may hold any name."""
    return re.sub(r"\\\{[a-z_]+\\\}", lambda _: _NAME, re.escape(template))


# The fixed sentences of the prelude and of the student edition's stubs: names and lines only.
_REASONS = tuple(
    re.compile(pattern)
    for pattern in (
        _sentence(prelude.NOT_WRITTEN),
        _sentence(prelude.NOT_DEFINED),
        _sentence(prelude.NOT_CALLABLE),
        *(f"raised RuntimeError: {_sentence(m)}{_LINE}" for m in edition.STUB_MESSAGES),
    )
)
_RAISED = re.compile(rf"raised ({_NAME})(?:: .*?)?{_LINE}", re.DOTALL)


def _reported(reason):
    """The kernel's reason for a failed call, as feedback may show it.

    The kernel is the student's: its reason is their text, and an exception's message could carry
    the hidden cases' inputs out (private ``--cases`` too). So only the prelude's fixed sentences
    pass whole; of an exception, its type and line; anything else becomes a fixed word.
    """
    reason = reason[:400]
    if any(pattern.fullmatch(reason) for pattern in _REASONS):
        return reason
    raised = _RAISED.fullmatch(reason)
    if raised:
        return f"raised {raised.group(1)}{raised.group(2) or ''}"
    if reason.startswith(prelude.UNREADABLE):
        return prelude.UNREADABLE
    return "failed"


def _decoded(text):
    """``(status, value)`` from the kernel's JSON reply; anything malformed is the call's error."""
    try:
        payload = json.loads(text)
        status = payload["status"]
        if status == "ok":
            return "ok", prelude.decode(payload["value"])
        if status not in ("error", "missing"):
            raise ValueError(status)
        return status, _reported(str(payload.get("reason", "failed")))
    except (ValueError, KeyError, TypeError, AttributeError, RecursionError) as error:
        return "error", f"the result could not be read as plain data ({type(error).__name__})"
