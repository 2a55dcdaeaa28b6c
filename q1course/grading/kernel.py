"""A student's notebook in a fresh kernel, and calls into it that bring back only JSON.

:class:`Session` starts a kernel (nbclient) in a temporary working directory, runs the
notebook's code cells with a time limit each, then loads :mod:`.prelude` and calls the student's
functions on case inputs. A cell that kills or wedges the kernel is skipped on a fresh kernel
(it costs what it breaks, not the whole notebook); a graded call that does the same costs its task,
and the kernel is rebuilt for the next one.
"""

import json
import math
import os
import shutil
import tempfile
import time
from pathlib import Path

import nbformat
from nbclient import NotebookClient
from nbclient.exceptions import DeadKernelError

from . import prelude

_TIMEOUT = "Q1GradeTimeout"
_PRELUDE = Path(prelude.__file__).read_text()
_NO_EXIT = ("def _q1grade_no_exit():\n    raise SystemExit('exit() would stop the kernel; the grader keeps it')\n"
            "get_ipython().ask_exit = _q1grade_no_exit\ndel _q1grade_no_exit")
MAX_CELL_OUTPUT_CHARS = 1_000_000  # characters a student cell may print before the rest is dropped


class _Client(NotebookClient):
    """nbclient with a per-cell output budget, so megabytes of prints cannot swamp the grader."""

    def output(self, outs, msg, display_id, cell_index):
        content = msg.get("content", {})
        data = content.get("data", {})
        if prelude.MIME in data:  # the grader's own result always gets through
            return super().output(outs, msg, display_id, cell_index)
        self.cell_bytes += len(str(content.get("text", ""))) + sum(len(str(v)) for v in data.values())
        if self.cell_bytes > MAX_CELL_OUTPUT_CHARS:
            self.flooded = True
            return None
        return super().output(outs, msg, display_id, cell_index)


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
        Temporary working directory of the kernel.
    cell_timeout, call_timeout : float
        Seconds a notebook cell, and a graded call, may take.
    deadline : float
        ``time.monotonic()`` after which nothing more is run for this notebook.
    """

    def __init__(self, notebook, workdir, cell_timeout, call_timeout, deadline):
        self.notebook = notebook
        self.workdir = str(workdir)
        self.cell_timeout = cell_timeout
        self.call_timeout = call_timeout
        self.deadline = deadline
        self.skip = set()
        self.notes = []
        self.client = None
        self._sockets = tempfile.mkdtemp(prefix="q1grade-ipc-")

    # -- kernel lifetime -------------------------------------------------------------------
    def _boot(self):
        scratch = nbformat.v4.new_notebook(metadata={"kernelspec": {"name": "python3", "display_name": "Python 3",
                                                                    "language": "python"}})
        self.client = _Client(scratch, allow_errors=True, interrupt_on_timeout=True, kernel_name="python3",
                              error_on_timeout={"ename": _TIMEOUT, "evalue": "time limit", "traceback": []},
                              timeout_func=lambda cell: cell.metadata.get("q1_timeout"),
                              record_timing=False, iopub_timeout=2, shutdown_kernel="immediate")
        self.client.cell_bytes, self.client.flooded = 0, False
        self.client.on_cell_executed = self._remember_reply
        self.client.km = self.client.create_kernel_manager()
        # Local sockets, outside the student's working directory: no TCP port, no "unencrypted TCP" warning.
        self.client.km.transport = "ipc"
        self.client.km.ip = os.path.join(self._sockets, "kernel")
        self.client.start_new_kernel(cwd=self.workdir, env=_env())
        self.client.start_new_kernel_client()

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
        shutil.rmtree(self._sockets, ignore_errors=True)

    def remaining(self):
        return self.deadline - time.monotonic()

    # -- running code ----------------------------------------------------------------------
    def _execute(self, source, timeout):
        """Run ``source``; return (status, cell) with status ok / error / timeout / died / flooded."""
        cell = nbformat.v4.new_code_cell(source)
        cell.metadata["q1_timeout"] = max(1, math.ceil(min(timeout, max(self.remaining(), 1))))
        self.client.nb.cells.append(cell)
        self.client.cell_bytes, self.client.flooded = 0, False
        self._reply = {}
        try:
            cell = self.client.execute_cell(cell, len(self.client.nb.cells) - 1, store_history=False)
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

    def _responsive(self):
        """After a timeout: does the kernel answer within a few seconds (was the interrupt heard)?"""
        try:
            status, _ = self._execute("pass", 3)
        except Exception:
            return False
        return status == "ok"

    def start(self):
        """Start the kernel and run the notebook's cells; return notes about what went wrong."""
        for _ in range(4):
            self._boot()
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
            f"__q1grade__ = {{}}\nexec(compile({_PRELUDE!r}, '<q1course-grader>', 'exec'), __q1grade__)", 30)
        if status != "ok":
            raise RuntimeError(f"the grader's helper could not be loaded in the kernel ({status})")
        return self.notes

    def _run_cells(self):
        """Run all code cells not skipped; return the index of one that killed or wedged the kernel."""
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
                    self.notes.append(f"cell {index + 1} ran past {self.cell_timeout:g} s and ignored the interrupt;"
                                      " it was skipped")
                    return index
                self.notes.append(f"cell {index + 1} ran past {self.cell_timeout:g} s and was interrupted")
            elif status == "flooded":
                self.notes.append(f"cell {index + 1} printed more than {MAX_CELL_OUTPUT_CHARS:,} characters; the rest was dropped")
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
            return "error", f"printed more than {MAX_CELL_OUTPUT_CHARS:,} characters while being called"
        return _result(cell)

    def fingerprint(self):
        status, cell = self._execute("__q1grade__['fingerprint']()", 30)
        if status != "ok":
            return None
        kind, value = _result(cell)
        return value if kind == "ok" else None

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
    texts = [o["data"][prelude.MIME] for o in cell.outputs
             if o.get("output_type") == "display_data" and prelude.MIME in o.get("data", {})]
    if not texts:
        errors = [o for o in cell.outputs if o.get("output_type") == "error"]
        detail = f" ({errors[-1].get('ename')})" if errors else ""
        return "error", f"no result came back from the kernel{detail}"
    try:
        payload = json.loads(texts[-1])
        status = payload["status"]
        if status == "ok":
            return "ok", prelude.decode(payload["value"])
        return status, str(payload.get("reason", "failed"))[:300]
    except (ValueError, KeyError, TypeError) as error:
        return "error", f"the result could not be read as plain data ({type(error).__name__})"
