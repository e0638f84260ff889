r"""The confinement of the student's process: hard limits, the student account, no new privileges, seccomp.

:func:`confine` runs in the child before the student's code, once and for good: hard limits (soft = hard:
memory, file size, CPU time, processes, open files, no core dumps, :class:`Limits`), the drop to the student
account where there is one, ``PR_SET_NO_NEW_PRIVS``, and in practice mode a seccomp filter refusing
``kill(-1)``, signals to process groups, ``setsid`` and ``setpgid`` (so everything the student starts stays in
the group the grader kills).  Standard library only: the sandbox's fresh interpreter loads this file beside
``child.py`` without importing the grading package.
"""

import importlib.util
import os
import sys
from dataclasses import dataclass

#: Address space (MB) added to the memory limit of a notebook's functions when torch is installed, not yet imported.
TORCH_ALLOWANCE_MB = 768


#: The longest call, import or check a grade may allow (a day): more is a hang, not a limit.
MAX_SECONDS = 86_400
#: The smallest and largest value of each integer limit: the memory and file sizes in MB within a 64-bit rlim_t,
#: the CPU backstop within a day, and process and file counts a confined student can be given.
INTEGER_LIMITS = {"memory_mb": (16, 2**20), "file_mb": (1, 2**20), "cpu_seconds": (1, MAX_SECONDS),
                   "processes": (1, 4096), "open_files": (16, 65_536), "max_restarts": (1, 1000)}


def check_seconds(value, name: str) -> None:
    """A time limit or budget: a positive number of seconds, at most :data:`MAX_SECONDS` (else ``ValueError``)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= MAX_SECONDS:
        raise ValueError(f"{name} must be a positive number of seconds, at most {MAX_SECONDS:,} (a day), got {value!r}")


@dataclass(frozen=True)
class Limits:
    """Limits of the student's process; all but the two times are hard limits (``setrlimit``, soft = hard).

    Attributes
    ----------
    timeout : float
        Seconds one call may take (the grader enforces it, so it holds for loops in C code too).
    import_timeout : float
        Seconds importing the submission may take.
    memory_mb : int
        Address space the child may add to what it has when it starts (``RLIMIT_AS``).
    file_mb : int
        Largest file the child may write, its captured output included (``RLIMIT_FSIZE``).
    cpu_seconds : int
        CPU-time backstop of one child (``RLIMIT_CPU``).
    processes : int
        Processes and threads the child may add to those of its user (``RLIMIT_NPROC``).
    open_files : int
        File descriptors one process may hold (``RLIMIT_NOFILE``).
    max_restarts : int
        Children started for one submission before the grader gives up on it.
    """

    timeout: float = 2.0
    import_timeout: float = 10.0
    memory_mb: int = 512
    file_mb: int = 16
    cpu_seconds: int = 600
    processes: int = 64
    open_files: int = 256
    max_restarts: int = 25

    def __post_init__(self) -> None:
        # a limit that cannot be set would be a sandbox without it: refuse it here, whoever builds the limits
        # (the command line, a notebook, a Gradescope bundle's settings).  The upper bounds keep every value within
        # what select() and setrlimit() take (a larger one overflowed there, and an honest student lost the check)
        for name in ("timeout", "import_timeout"):
            check_seconds(getattr(self, name), f"Limits.{name}")
        for name, (least, most) in INTEGER_LIMITS.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not least <= value <= most:
                raise ValueError(f"Limits.{name} must be an integer from {least} to {most:,}, got {value!r}")


def confine(limits: Limits, seccomp: bool = False, drop: tuple[int, int] | None = None, torch: bool = False) -> None:
    """Confine this process for good; raises ``OSError`` if a promise cannot be kept on Linux.

    ``torch``: functions whose source the grader cannot read (a notebook's) may import torch, so they get
    :data:`TORCH_ALLOWANCE_MB` more address space for torch's own mappings; a file that mentions torch has it
    imported by the grader before this, and no allowance.
    """
    import resource  # POSIX-only: reached only in the student's process

    mb, linux = 1 << 20, sys.platform.startswith("linux")
    processes = _tasks(drop[0] if drop else os.getuid()) + limits.processes
    rules = {"RLIMIT_CORE": 0, "RLIMIT_FSIZE": limits.file_mb * mb, "RLIMIT_CPU": limits.cpu_seconds,
             "RLIMIT_NOFILE": limits.open_files, "RLIMIT_NPROC": processes}
    size = _address_space()
    if size:  # torch maps ~500 MB of address space on import: a student who imports it keeps memory_mb for data
        allowance = TORCH_ALLOWANCE_MB if torch and "torch" not in sys.modules and _installed("torch") else 0
        rules["RLIMIT_AS"] = size + (limits.memory_mb + allowance) * mb
    for name, value in rules.items():
        rule = getattr(resource, name, None)
        try:
            hard = resource.getrlimit(rule)[1]
            value = value if hard == resource.RLIM_INFINITY else min(value, hard)
            resource.setrlimit(rule, (value, value))
        except (OSError, ValueError, TypeError):
            if linux:
                raise OSError(f"could not set the hard limit {name}") from None
    if drop is not None:
        os.setgroups([])
        os.setresgid(drop[1], drop[1], drop[1])
        os.setresuid(drop[0], drop[0], drop[0])
        if 0 in os.getresuid() + os.getresgid():
            raise OSError("still root after dropping to the student account")
    if seccomp or drop is not None:
        prctl(38, 1)  # PR_SET_NO_NEW_PRIVS: no setuid program can give the privileges back
    if seccomp:
        _seccomp()


def prctl(option: int, value: int) -> None:
    """``prctl(option, value, 0, 0, 0)``; raises ``OSError`` when it fails (``AttributeError`` where there is none)."""
    import ctypes  # Linux-only prctl

    if ctypes.CDLL(None, use_errno=True).prctl(option, value, 0, 0, 0) != 0:
        raise OSError(ctypes.get_errno(), f"prctl({option}) failed")


#: Per architecture: the audit arch, the numbers of kill, setsid and setpgid, and whether x32 numbers exist.
_SYSCALLS = {"x86_64": (0xC000003E, 62, 112, 109, True), "aarch64": (0xC00000B7, 129, 157, 154, False)}


def _seccomp() -> None:
    """Refuse (EPERM) ``kill`` of a pid < 0 (``kill(-1)``, any process group) and ``setsid``/``setpgid``."""
    import ctypes  # Linux-only

    machine = os.uname().machine
    if machine not in _SYSCALLS:
        raise OSError(f"no seccomp filter for the {machine} architecture")
    arch, kill, setsid, setpgid, x32 = _SYSCALLS[machine]
    load, jeq, jge, jset, ret = 0x20, 0x15, 0x35, 0x45, 0x06
    allow, deny = 0x7FFF0000, 0x00050000 | 1  # SECCOMP_RET_ALLOW, SECCOMP_RET_ERRNO | EPERM
    program = [(load, 0, 0, 4), (jeq, 1, 0, arch), (ret, 0, 0, deny), (load, 0, 0, 0)]  # foreign arch: refused
    checks = ([(jge, "deny", 0, 0x40000000)] if x32 else []) + [(jeq, "deny", 0, setsid), (jeq, "deny", 0, setpgid)]
    program += checks + [(jeq, 1, 0, kill), (ret, 0, 0, allow), (load, 0, 0, 16), (jset, "deny", 0, 0x80000000),
                         (ret, 0, 0, allow), (ret, 0, 0, deny)]
    last = len(program) - 1
    program = [(op, last - i - 1 if jt == "deny" else jt, jf, k) for i, (op, jt, jf, k) in enumerate(program)]

    class Instruction(ctypes.Structure):
        _fields_ = [("code", ctypes.c_ushort), ("jt", ctypes.c_ubyte), ("jf", ctypes.c_ubyte), ("k", ctypes.c_uint)]

    class Program(ctypes.Structure):
        _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.POINTER(Instruction))]

    instructions = (Instruction * len(program))(*[Instruction(*row) for row in program])
    if ctypes.CDLL(None, use_errno=True).prctl(22, 2, ctypes.byref(Program(len(program), instructions)), 0, 0):
        raise OSError(ctypes.get_errno(), "the seccomp filter could not be installed")


def _tasks(uid: int) -> int:
    """Processes and threads of ``uid`` now (what ``RLIMIT_NPROC`` counts), from /proc; 0 where unknown."""
    count = 0
    try:
        names = [name for name in os.listdir("/proc") if name.isdigit()]
    except OSError:
        return 0
    for name in names:
        try:
            with open(f"/proc/{name}/status") as status:
                fields = dict(line.split(":", 1) for line in status if ":" in line)
            if int(fields["Uid"].split()[0]) == uid:
                count += int(fields.get("Threads", "1"))
        except (OSError, ValueError, KeyError):
            continue
    return count


def _address_space() -> int:
    """Bytes of virtual memory this process has (Linux: /proc/self/status VmSize); 0 where unknown."""
    try:
        with open("/proc/self/status") as status:
            return next((int(line.split()[1]) * 1024 for line in status if line.startswith("VmSize:")), 0)
    except OSError:
        return 0


def _installed(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):
        return False
