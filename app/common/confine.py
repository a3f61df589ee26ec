"""Kernel confinement of the calling process (Linux), through ``prctl`` and raw syscalls by ctypes:
``no_new_privs``, no capabilities, a Landlock ruleset (filesystem: read-only beneath given roots;
TCP: nothing; abstract unix sockets and signals: scoped to the process) and a seccomp filter (no
socket, no exec, no namespace, mount, ptrace, io_uring, bpf, reboot & co; no open for writing, no
path changes, no raised limits).

Each layer is applied where the kernel allows it and skipped with its reason where it does not
(``Confinement.missing``); nothing here can be undone, so callers apply it to a short-lived process
(app/mesh/isolate.py). Syscall numbers are those of x86_64; on another architecture the seccomp
layer is skipped with that reason (Landlock's numbers are the same on every
architecture).
"""

from __future__ import annotations

import ctypes
import os
import platform
import signal
import struct
from collections.abc import Iterable
from dataclasses import dataclass, field

PR_SET_PDEATHSIG = 1
PR_CAPBSET_DROP, PR_CAP_AMBIENT, PR_CAP_AMBIENT_CLEAR_ALL = 24, 47, 4
_LINUX_CAPABILITY_VERSION_3 = 0x20080522
PR_SET_NO_NEW_PRIVS = 38
PR_SET_SECCOMP = 22
SECCOMP_MODE_FILTER = 2
_SYS_LANDLOCK_CREATE_RULESET, _SYS_LANDLOCK_ADD_RULE, _SYS_LANDLOCK_RESTRICT_SELF = 444, 445, 446
_LANDLOCK_CREATE_RULESET_VERSION = 1
_LANDLOCK_RULE_PATH_BENEATH = 1

# Landlock filesystem rights by ABI version: ABI 1 has bits 0-12, 2 adds REFER, 3 TRUNCATE, 5 IOCTL_DEV
_FS_EXECUTE, _FS_READ_FILE, _FS_READ_DIR = 1 << 0, 1 << 2, 1 << 3
_FS_RIGHTS_BY_ABI = {1: (1 << 13) - 1, 2: (1 << 14) - 1, 3: (1 << 15) - 1, 5: (1 << 16) - 1}
_NET_BIND_CONNECT_TCP = 0b11  # ABI 4
_SCOPE_ABSTRACT_UNIX_SIGNAL = 0b11  # ABI 6

# seccomp BPF (linux/filter.h, linux/seccomp.h, linux/audit.h)
_LD_W_ABS, _JEQ_K, _JSET_K, _JGE_K, _RET_K = 0x20, 0x15, 0x45, 0x35, 0x06
_RET_ALLOW, _RET_ERRNO, _RET_KILL_PROCESS = 0x7FFF0000, 0x00050000, 0x80000000
_AUDIT_ARCH_X86_64 = 0xC000003E
_X32_SYSCALL_BIT = 0x40000000
_EPERM = 1
# x86_64 numbers of what a parser never needs: sockets, exec, namespaces and mounts, other
# processes' memory, kernel attack surface (io_uring, bpf, perf, userfaultfd, keys, modules)
DENIED_SYSCALLS = {
    "socket": 41, "connect": 42, "accept": 43, "bind": 49, "listen": 50, "socketpair": 53,
    "accept4": 288, "execve": 59, "execveat": 322, "ptrace": 101, "process_vm_readv": 310,
    "process_vm_writev": 311, "mount": 165, "umount2": 166, "unshare": 272, "setns": 308,
    "chroot": 161, "pivot_root": 155, "io_uring_setup": 425, "io_uring_enter": 426,
    "io_uring_register": 427, "bpf": 321, "perf_event_open": 298, "userfaultfd": 323,
    "add_key": 248, "request_key": 249, "keyctl": 250, "kexec_load": 246, "init_module": 175,
    "finit_module": 313, "name_to_handle_at": 303, "open_by_handle_at": 304, "openat2": 437,
    "setrlimit": 160,  # the inherited RLIMIT_AS stays (prlimit64 below: reading it is allowed)
    # the machine's own state (capabilities are dropped too; this holds where they cannot be)
    "reboot": 169, "swapon": 167, "swapoff": 168, "sethostname": 170, "setdomainname": 171,
    "settimeofday": 164, "clock_settime": 227, "adjtimex": 159, "delete_module": 176, "acct": 163,
    "quotactl": 179, "syslog": 103, "iopl": 172, "ioperm": 173, "pidfd_getfd": 438,
    # paths: create, remove, rename, link, change (the parser writes nothing)
    "creat": 85, "truncate": 76, "rename": 82, "mkdir": 83, "rmdir": 84, "link": 86, "unlink": 87,
    "symlink": 88, "chmod": 90, "chown": 92, "lchown": 94, "mknod": 133, "mkdirat": 258,
    "mknodat": 259, "fchownat": 260, "unlinkat": 263, "renameat": 264, "linkat": 265,
    "symlinkat": 266, "fchmodat": 268, "renameat2": 316,
}
_PRLIMIT64 = 302  # refused when it sets a limit (its third argument, new_limit, is not NULL)
# open(2) and openat(2) with any of these flags are refused: (number, index of the flags argument)
_OPEN_CALLS = ((2, 1), (257, 2))
_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND


LAYERS = ("no_new_privs", "capabilities", "landlock", "seccomp")  # in the order they are applied


@dataclass
class Confinement:
    """What ``confine`` applied (layer names) and, for each layer it could not, the reason."""

    applied: list[str] = field(default_factory=list)
    missing: dict[str, str] = field(default_factory=dict)


def _libc() -> ctypes.CDLL:
    libc = ctypes.CDLL(None, use_errno=True)
    libc.syscall.restype = ctypes.c_long
    libc.prctl.restype = ctypes.c_int
    return libc


def _fail(name: str) -> OSError:
    errno = ctypes.get_errno()
    return OSError(errno, f"{name}: {os.strerror(errno)}")


def die_with_parent() -> None:
    """prctl(PR_SET_PDEATHSIG, SIGKILL): this process is killed when the thread that forked it ends."""
    if _libc().prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0) != 0:
        raise _fail("PR_SET_PDEATHSIG")


def drop_capabilities() -> None:
    """Empty this process's capability sets (effective, permitted, inheritable, ambient) and, where
    it may (CAP_SETPCAP), its bounding set: a parser running as root keeps root's uid, not its
    powers."""
    libc = _libc()
    for capability in range(_last_capability() + 1):
        libc.prctl(PR_CAPBSET_DROP, capability, 0, 0, 0)  # EPERM without CAP_SETPCAP: no exec follows
    libc.prctl(PR_CAP_AMBIENT, PR_CAP_AMBIENT_CLEAR_ALL, 0, 0, 0)
    header = ctypes.create_string_buffer(struct.pack("=Ii", _LINUX_CAPABILITY_VERSION_3, 0), 8)
    data = ctypes.create_string_buffer(bytes(24), 24)  # two empty {effective, permitted, inheritable}
    if libc.capset(header, data) != 0:  # glibc's wrapper: the same on every architecture
        raise _fail("capset")


def _last_capability() -> int:
    try:
        with open("/proc/sys/kernel/cap_last_cap") as handle:
            return int(handle.read())
    except (OSError, ValueError):
        return 40


def set_no_new_privs() -> None:
    """prctl(PR_SET_NO_NEW_PRIVS): no exec may gain privileges again (setuid, file capabilities)."""
    if _libc().prctl(PR_SET_NO_NEW_PRIVS, 1, 0, 0, 0) != 0:
        raise _fail("PR_SET_NO_NEW_PRIVS")


def landlock_abi() -> int:
    """The kernel's Landlock ABI version; 0 where Landlock is absent, disabled or filtered out."""
    version = _libc().syscall(_SYS_LANDLOCK_CREATE_RULESET, None, 0, _LANDLOCK_CREATE_RULESET_VERSION)
    return max(0, int(version))


def _fs_rights(abi: int) -> int:
    return max(rights for version, rights in _FS_RIGHTS_BY_ABI.items() if version <= abi)


def restrict_filesystem(read_roots: Iterable[str], abi: int) -> None:
    """Landlock: from now on this process may only read (and map) files beneath ``read_roots``
    (folders or single files), write nothing, connect or bind no TCP port and, from ABI 6, reach
    no abstract unix socket and signal no process outside itself."""
    libc = _libc()
    handled_fs = _fs_rights(abi)
    handled_net = _NET_BIND_CONNECT_TCP if abi >= 4 else 0
    attr = struct.pack("QQQ", handled_fs, handled_net, _SCOPE_ABSTRACT_UNIX_SIGNAL if abi >= 6 else 0)
    size = 24 if abi >= 6 else 16 if abi >= 4 else 8
    buffer = ctypes.create_string_buffer(attr[:size], size)
    ruleset = int(libc.syscall(_SYS_LANDLOCK_CREATE_RULESET, buffer, ctypes.c_size_t(size), 0))
    if ruleset < 0:
        raise _fail("landlock_create_ruleset")
    try:
        for root in read_roots:
            _allow_beneath(libc, ruleset, root)
        if libc.syscall(_SYS_LANDLOCK_RESTRICT_SELF, ruleset, 0) != 0:
            raise _fail("landlock_restrict_self")
    finally:
        os.close(ruleset)


def _allow_beneath(libc: ctypes.CDLL, ruleset: int, root: str) -> None:
    try:
        fd = os.open(root, os.O_PATH | os.O_CLOEXEC)
    except OSError:
        return  # a root that does not exist here grants nothing
    try:
        rights = _FS_EXECUTE | _FS_READ_FILE | (_FS_READ_DIR if os.path.isdir(root) else 0)
        rule = ctypes.create_string_buffer(struct.pack("=Qi", rights, fd), 12)
        if libc.syscall(_SYS_LANDLOCK_ADD_RULE, ruleset, _LANDLOCK_RULE_PATH_BENEATH, rule, 0) != 0:
            raise _fail(f"landlock_add_rule {root}")
    finally:
        os.close(fd)


def _bpf(code: int, k: int, jt: int = 0, jf: int = 0) -> bytes:
    return struct.pack("=HBBI", code, jt, jf, k)


def seccomp_program() -> bytes:
    """The BPF program: kill on a foreign architecture, EPERM for x32 calls, DENIED_SYSCALLS and an
    open/openat whose flags write, create or truncate and a prlimit64 that sets a limit; allow the
    rest."""
    errno = _RET_ERRNO | _EPERM
    program = [
        _bpf(_LD_W_ABS, 4),  # seccomp_data.arch
        _bpf(_JEQ_K, _AUDIT_ARCH_X86_64, jt=1),
        _bpf(_RET_K, _RET_KILL_PROCESS),
        _bpf(_LD_W_ABS, 0),  # seccomp_data.nr
        _bpf(_JGE_K, _X32_SYSCALL_BIT, jf=1),
        _bpf(_RET_K, errno),
    ]
    for number in sorted(DENIED_SYSCALLS.values()):
        program += [_bpf(_JEQ_K, number, jf=1), _bpf(_RET_K, errno)]
    for number, argument in _OPEN_CALLS:
        program += [
            _bpf(_JEQ_K, number, jf=3),
            _bpf(_LD_W_ABS, 16 + 8 * argument),  # seccomp_data.args[argument], low 32 bits
            _bpf(_JSET_K, _WRITE_FLAGS, jt=0, jf=1),
            _bpf(_RET_K, errno),
            _bpf(_LD_W_ABS, 0),  # back to the number (reached by the flags that only read)
        ]
    program += [
        _bpf(_JEQ_K, _PRLIMIT64, jf=5),
        _bpf(_LD_W_ABS, 16 + 8 * 2),  # args[2], low 32 bits
        _bpf(_JEQ_K, 0, jf=2),
        _bpf(_LD_W_ABS, 16 + 8 * 2 + 4),  # high 32 bits
        _bpf(_JEQ_K, 0, jt=1),
        _bpf(_RET_K, errno),
    ]
    program.append(_bpf(_RET_K, _RET_ALLOW))
    return b"".join(program)


def install_seccomp() -> None:
    """Load ``seccomp_program`` into this thread (needs no_new_privs, or CAP_SYS_ADMIN)."""

    class SockFprog(ctypes.Structure):
        _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.c_char_p)]

    program = seccomp_program()
    fprog = SockFprog(len(program) // 8, program)
    if _libc().prctl(PR_SET_SECCOMP, SECCOMP_MODE_FILTER, ctypes.byref(fprog), 0, 0) != 0:
        raise _fail("PR_SET_SECCOMP")


def confine(read_roots: Iterable[str]) -> Confinement:
    """Apply every layer the kernel allows to this process (to every thread it starts later)."""
    done = Confinement()
    if not platform.system() == "Linux":
        done.missing["all"] = f"not Linux ({platform.system()})"
        return done
    layers = [("no_new_privs", set_no_new_privs), ("capabilities", drop_capabilities)]
    abi = landlock_abi()
    if abi:
        layers.append(("landlock", lambda: restrict_filesystem(read_roots, abi)))
    else:
        done.missing["landlock"] = f"the kernel offers no Landlock ({_errno_text()})"
    if platform.machine() in ("x86_64", "AMD64"):
        layers.append(("seccomp", install_seccomp))
    else:
        done.missing["seccomp"] = f"no syscall table for {platform.machine()}"
    for name, apply in layers:
        try:
            apply()
            done.applied.append(name)
        except OSError as exc:
            done.missing[name] = str(exc)
    return done


def _errno_text() -> str:
    errno = ctypes.get_errno()
    return os.strerror(errno) if errno else "disabled"
