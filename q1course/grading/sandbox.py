"""The bubblewrap sandbox a graded kernel runs in (Linux).

:func:`command` wraps a kernel's command line so that the kernel sees only: the system's
``/usr`` (and the usual ``/bin``, ``/lib`` links, a few ``/etc`` files), the grader's Python
read-only, the exercise's student edition of q1course (:mod:`.edition`) where the package lives,
a private tmpfs ``/tmp`` and ``HOME`` (its working folder, a copy of the submission's folder, is
there), the submission's folder read-only and the folder of the kernel's connection sockets. It
has its own user, PID, IPC, UTS and network namespaces (no network at all), dies with the worker,
and has limits on processes, address space, file size and CPU time, so a fork or memory bomb
costs its own notebook.

Run as root, the sandbox is built by root (so it can bind an interpreter under ``/root``) and the
kernel then drops to ``nobody`` (uid 65534) in a user namespace of its own: the kernel would
ignore the process limit as uid 0. Run as another user, bwrap builds an unprivileged user
namespace and the kernel keeps that user's uid outside.
"""

import contextlib
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

NOBODY = 65534
HOME = "/home/student"
WORK = "/home/student/work"
SUBMISSION = "/home/student/.submission"
SUBMISSION_COPY = (
    f"import shutil\nshutil.copytree({SUBMISSION!r}, {WORK!r}, dirs_exist_ok=True)\ndel shutil"
)
"""The kernel's first cell in the sandbox: the submission's files into its working folder."""
_TOOLS = ("bwrap", "prlimit", "setpriv", "unshare")
_ETC = (
    "alternatives",
    "ld.so.cache",
    "ld.so.conf",
    "ld.so.conf.d",
    "fonts",
    "localtime",
    "passwd",
    "group",
    "nsswitch.conf",
    "mime.types",
)
"""/etc entries a Python kernel with matplotlib and OpenGL needs; nothing else of /etc."""
_PASSED_ENV = ("MUJOCO_GL", "PYOPENGL_PLATFORM", "EGL_PLATFORM", "LIBGL_ALWAYS_SOFTWARE")


@dataclass(frozen=True)
class Limits:
    """Resource limits of a sandboxed kernel (each applies to the kernel and what it starts)."""

    processes: int = 128
    """Tasks (processes and threads) of the kernel's user in its namespace."""
    memory_bytes: int = 4 << 30
    """Address space of each process (bytes)."""
    file_bytes: int = 256 << 20
    """Largest file a process may write (bytes); also the size of /tmp and HOME."""
    cpu_seconds: int = 600
    """CPU time of each process (seconds)."""
    total_memory_bytes: int = 4 << 30
    """Memory of the whole sandbox, every process and its tmpfs pages together (bytes): a cgroup's
    limit where the grader can make one (root, cgroups v1 or v2), see :class:`Cgroup`."""


class Unavailable(RuntimeError):
    """The sandbox cannot start on this machine (the message says why and what to install)."""


def _as_root():
    return os.geteuid() == 0


def check():
    """Raise :class:`Unavailable` unless a sandboxed process can start here; return nothing."""
    if not sys.platform.startswith("linux"):
        raise Unavailable(
            f"the grading sandbox needs Linux (bubblewrap); this is {sys.platform}. "
            "Grade on Linux, or pass --no-sandbox for submissions you trust"
        )
    missing = [tool for tool in _TOOLS if shutil.which(tool) is None]
    if missing:
        raise Unavailable(
            f"the grading sandbox needs {', '.join(missing)} on PATH: install the Debian "
            "packages bubblewrap and util-linux (`make system-libs` as root, or "
            "`sudo apt-get install bubblewrap util-linux`), or pass --no-sandbox"
        )
    probe = subprocess.run(
        _bwrap_prefix() + _system_binds() + ["true"], capture_output=True, text=True, timeout=30
    )
    if probe.returncode != 0:
        detail = (probe.stderr.strip().splitlines() or [""])[-1][:200]
        raise Unavailable(
            f"bubblewrap could not start a sandbox ({detail}); user namespaces may be "
            "disabled (sysctl kernel.unprivileged_userns_clone=1, or "
            "user.max_user_namespaces > 0), or pass --no-sandbox"
        )


def _bwrap_prefix():
    common = [
        "bwrap",
        "--die-with-parent",
        "--new-session",
        "--unshare-pid",
        "--unshare-net",
        "--unshare-ipc",
        "--unshare-uts",
        "--unshare-cgroup-try",
        "--hostname",
        "sandbox",
    ]
    if _as_root():
        # Built by root without a user namespace; the payload drops to nobody (see the module doc).
        return common + ["--cap-add", "CAP_SETUID", "--cap-add", "CAP_SETGID"]
    return common + ["--unshare-user", "--disable-userns"]


def _system_binds():
    args = ["--ro-bind", "/usr", "/usr"]
    for name in ("bin", "sbin", "lib", "lib32", "lib64"):
        path = Path("/") / name
        if path.is_symlink():
            args += ["--symlink", os.readlink(path), str(path)]
        elif path.is_dir():
            args += ["--ro-bind", str(path), str(path)]
    for name in _ETC:
        if (Path("/etc") / name).exists():
            args += ["--ro-bind", f"/etc/{name}", f"/etc/{name}"]
    return args + ["--proc", "/proc", "--dev", "/dev"]


def _python_roots():
    """Folders the grader's interpreter and its packages live in (the venv and the base Python)."""
    roots = {
        Path(p).resolve()
        for p in (sys.prefix, sys.base_prefix, sys.exec_prefix, sys.base_exec_prefix)
    }
    roots.add(Path(os.path.realpath(sys.executable)).parent.parent)
    # A root inside another is bound with it; keep the outermost ones only.
    return sorted(r for r in roots if not any(o != r and o in r.parents for o in roots))


def _ancestor_dirs(paths, made):
    """``--dir`` options for the parents of each path (bwrap would make them mode 0700)."""
    args = []
    for path in paths:
        for parent in reversed(Path(path).parents):
            if str(parent) != "/" and str(parent) not in made:
                made.add(str(parent))
                args += ["--perms", "0755", "--dir", str(parent)]
    return args


def command(kernel_argv, *, work, sockets, edition, package_dir, limits=Limits()):
    """The command line that runs ``kernel_argv`` inside the sandbox.

    Parameters
    ----------
    kernel_argv : list of str
        The kernel's own command (``sys.executable -m ipykernel_launcher -f CONNECTION``).
    work : path
        The submission's files, bound read-only and copied into the kernel's ``WORK`` folder (its
        current directory) by the first cell, :data:`SUBMISSION_COPY`.
    sockets : path
        Folder of the connection file and the ``ipc`` sockets, bound at the same path.
    edition : path
        The student edition of q1course, bound read-only over ``package_dir``.
    package_dir : path
        Where q1course is installed (the real one is not reachable inside).
    limits : Limits
    """
    package_dir = Path(package_dir)
    made = {"/usr", "/tmp", "/proc", "/dev", "/home", HOME}
    args = _bwrap_prefix() + _system_binds()
    for folder in ("/tmp", HOME):  # first, so that binds below them are not hidden by the tmpfs
        args += ["--perms", "1777", "--size", str(limits.file_bytes), "--tmpfs", folder]
    roots = [str(r) for r in _python_roots()]
    args += _ancestor_dirs(roots + [str(package_dir), str(sockets)], made)
    for root in roots:
        args += ["--ro-bind", root, root]
    # The submission's files are bound read-only; the kernel works on a copy in its HOME tmpfs
    # (SUBMISSION_COPY), so all it writes is bounded by the tmpfs size, never on the host's disk.
    args += [
        "--perms",
        "1777",
        "--dir",
        WORK,
        "--ro-bind",
        str(work),
        SUBMISSION,
        "--bind",
        str(sockets),
        str(sockets),
        "--ro-bind",
        str(edition),
        str(package_dir),
        "--chdir",
        WORK,
        "--clearenv",
    ]
    env = {
        "HOME": HOME,
        "TMPDIR": "/tmp",
        "LANG": "C.UTF-8",
        "PATH": f"{Path(sys.executable).parent}:/usr/bin:/bin",
        "PYTHONPATH": str(package_dir.parent),
        "PYTHONHASHSEED": "0",
        "PYTHONDONTWRITEBYTECODE": "1",
        "MPLBACKEND": "Agg",
        "USER": "student",
        "LOGNAME": "student",
    }
    env.update({k: os.environ[k] for k in _PASSED_ENV if k in os.environ})
    for key, value in env.items():
        args += ["--setenv", key, value]
    payload = [
        "prlimit",
        f"--nproc={limits.processes}",
        f"--as={limits.memory_bytes}",
        f"--fsize={limits.file_bytes}",
        f"--cpu={limits.cpu_seconds}",
        "--core=0",
        "--",
    ]
    if _as_root():
        payload = [
            "setpriv",
            f"--reuid={NOBODY}",
            f"--regid={NOBODY}",
            "--clear-groups",
            "--inh-caps=-all",
            "unshare",
            "--user",
            "--",
        ] + payload
    return args + ["--"] + payload + list(kernel_argv)


_CGROUP_ROOT = Path("/sys/fs/cgroup")


class Cgroup:
    """A cgroup per sandbox with a memory and a process limit for all of it together (root only).

    ``Cgroup(limits)`` makes the groups (cgroups v2 with the memory and pids controllers, else
    the v1 ``memory`` and ``pids`` hierarchies); :attr:`available` is False when neither can be
    made here (not root, or no such controllers), and then only the per-process limits hold.
    :meth:`prefix` is a command prefix that moves the process into the groups, and sets its
    ``oom_score_adj`` to 1000 (the kernel's OOM killer takes a sandbox before the grader), before
    it runs the rest. :meth:`remove` kills what is left in the groups and removes them.
    """

    _count = 0

    def __init__(self, limits=Limits()):
        Cgroup._count += 1
        name = f"q1grade-{os.getpid()}-{Cgroup._count}"
        self.folders = []
        if not _as_root():
            return
        unified = _CGROUP_ROOT / "cgroup.controllers"
        try:
            if unified.exists() and {"memory", "pids"} <= set(unified.read_text().split()):
                self._make(
                    _CGROUP_ROOT / name,
                    {
                        "memory.max": limits.total_memory_bytes,
                        "memory.swap.max": 0,
                        "pids.max": limits.processes,
                    },
                )
            elif (_CGROUP_ROOT / "memory").is_dir() and (_CGROUP_ROOT / "pids").is_dir():
                self._make(
                    _CGROUP_ROOT / "memory" / name,
                    {
                        "memory.limit_in_bytes": limits.total_memory_bytes,
                        "memory.memsw.limit_in_bytes": limits.total_memory_bytes,
                    },
                )
                self._make(_CGROUP_ROOT / "pids" / name, {"pids.max": limits.processes})
        except OSError:
            self.remove()

    def _make(self, folder, settings):
        folder.mkdir()
        self.folders.append(folder)
        for key, value in settings.items():
            if (folder / key).exists():  # memsw and swap.max only exist with swap accounting
                (folder / key).write_text(str(value))

    @property
    def available(self):
        return bool(self.folders)

    def prefix(self):
        """``sh -c`` joining the groups (and oom_score_adj 1000), then ``exec`` of the rest."""
        steps = ["echo 1000 > /proc/self/oom_score_adj"]
        steps += [f"echo $$ > {shlex.quote(str(f / 'cgroup.procs'))}" for f in self.folders]
        return ["sh", "-c", " && ".join(steps) + ' && exec "$@"', "q1grade-sandbox"]

    def pids(self):
        found = set()
        for folder in self.folders:
            with contextlib.suppress(OSError):
                found |= {int(p) for p in (folder / "cgroup.procs").read_text().split()}
        return found

    def remove(self):
        """SIGKILL every process still in the groups, then remove them."""
        for _ in range(200):  # up to 10 s: a loaded machine may take a while to reap them
            left = self.pids()
            for pid in left:
                with contextlib.suppress(OSError):
                    os.kill(pid, signal.SIGKILL)
            for folder in list(self.folders):
                with contextlib.suppress(OSError):
                    folder.rmdir()
                    self.folders.remove(folder)
            if not self.folders:
                return
            time.sleep(0.05)


def remove_cgroups_of(pid):
    """Remove the cgroups a worker ``pid`` made (and kill what is left in them): the batch's
    clean-up after a worker it had to kill, which could not remove its own."""
    for hierarchy in (_CGROUP_ROOT, _CGROUP_ROOT / "memory", _CGROUP_ROOT / "pids"):
        with contextlib.suppress(OSError):
            for folder in hierarchy.glob(f"q1grade-{int(pid)}-*"):
                group = Cgroup.__new__(Cgroup)
                group.folders = [folder]
                group.remove()


def lock(folder):
    """As root, take ``folder`` back from the sandbox's user: it can create no more files there.

    The kernel's socket folder is the one folder on the host's disk it may write to; once the
    kernel has made its sockets, nothing else needs to be made there. (Without root the kernel has
    the grader's uid and could change the folder's mode back, so there is nothing to gain.)
    """
    if _as_root():
        os.chown(folder, 0, 0)
        os.chmod(folder, 0o755)


def hand_over(*paths):
    """As root, give ``paths`` (folders recursively, files) to the sandboxed kernel's user."""
    if not _as_root():
        return
    for path in paths:
        path = Path(path)
        targets = [path, *path.rglob("*")] if path.is_dir() else [path]
        for target in targets:
            os.chown(target, NOBODY, NOBODY, follow_symlinks=False)
