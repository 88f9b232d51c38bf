"""Debian roots for the portability tests (tests/test_portable.py), made with debootstrap.

A root is built once per machine and cached outside the repository, in
``/var/cache/railride-test-roots/<name>`` (``$RAILRIDE_TEST_ROOTS`` overrides the folder), so
later test runs and CI on the same machine reuse it. It is built in a temporary folder next to
its final place and renamed when complete, so a root that exists is whole; a lock file per root
keeps two processes from building one root at once (the second waits, then finds it built).

    python -m tests.roots bookworm trixie bullseye      # build (as root), print time and size

Roots:

``bookworm``  Debian 12 minbase and nothing else: no Python at all (checked after the build).
``trixie``    Debian 13 minbase with python3.13 and python3-venv, and a venv in /opt/venv with
              fmpy and numpy from PyPI (pip runs under chroot, with the host's CA bundle).
``bullseye``  Debian 11 minbase (glibc 2.31) with gcc, which compiles the C master there: one
              built on this machine needs glibc >= 2.34. (``gcc --sysroot`` from here fails:
              the root's ld.so link is absolute and resolves outside the root.)

Commands run in a root in a private mount namespace (``unshare -m``) that binds /proc and /dev
into it and chroots, so nothing stays mounted when they end.
"""

from __future__ import annotations

import argparse
import fcntl
import os
import shlex
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

CACHE = Path(os.environ.get("RAILRIDE_TEST_ROOTS", "/var/cache/railride-test-roots"))
MIRROR = "http://deb.debian.org/debian"
HOST_CA = Path("/etc/ssl/certs/ca-certificates.crt")
VENV = "/opt/venv"                          # inside the trixie root
PYPI = ("fmpy==0.3.32", "numpy==2.3.5")     # the trixie venv: numpy not the build's 2.4
PATH = "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin"


@dataclass(frozen=True)
class Spec:
    suite: str
    include: tuple[str, ...]
    minutes: float          # about how long a build takes (2 cores, a fast link to the archive)


ROOTS = {
    # measured on the 2-core machine, twice: 44-74 s and 170 MB; 92-152 s and 424 MB (the venv
    # 214 MB); 97-99 s and 347 MB
    "bookworm": Spec("bookworm", (), 1.5),
    "trixie": Spec("trixie", ("python3.13", "python3-venv"), 3),
    "bullseye": Spec("bullseye", ("gcc", "libc6-dev"), 2),
}


class Unavailable(Exception):
    """A root cannot be built here; the message says what is missing."""


_failed: dict[str, Unavailable] = {}    # builds that failed in this process: not tried again


def path(name: str) -> Path:
    return CACHE / name


def stamp(name: str) -> str:
    """What a root is made of, written into it: a cached root with another stamp is stale."""
    spec = ROOTS[name]
    return " ".join([spec.suite, "minbase", *spec.include, *(PYPI if name == "trixie" else ())])


def cached(name: str) -> bool:
    marker = path(name) / "railride-root"
    return marker.is_file() and marker.read_text() == stamp(name)


def cannot_build() -> str | None:
    """Why roots cannot be built on this machine, or None."""
    if os.geteuid() != 0:
        return "not root: debootstrap, chroot and unshare need root (CAP_SYS_ADMIN)"
    if _tool("debootstrap") is None:
        return "debootstrap not installed: apt-get install debootstrap"
    try:
        socket.create_connection(("deb.debian.org", 80), timeout=10).close()
    except OSError as error:
        return f"cannot reach the Debian archive (deb.debian.org:80: {error})"
    return None


#: where the system's tools are, also when PATH leaves the sbin folders out (chroot, mount)
_SYSTEM_PATH = os.pathsep.join([os.environ.get("PATH", ""), "/usr/sbin", "/sbin", "/usr/bin",
                                "/bin"])


def _tool(name: str) -> str | None:
    """The path of a system tool, or None."""
    return shutil.which(name, path=_SYSTEM_PATH)


def cannot_enter() -> str | None:
    """Why commands cannot run in a root or a mount namespace here, or None."""
    if os.geteuid() != 0:
        return "not root: unshare -m and chroot need CAP_SYS_ADMIN and CAP_SYS_CHROOT"
    for name in ("unshare", "chroot", "mount"):
        if _tool(name) is None:
            return f"{name} not installed (util-linux, coreutils)"
    probe = subprocess.run([_tool("unshare"), "-m", "--propagation", "private", "true"],
                           capture_output=True, text=True)
    if probe.returncode != 0:
        return f"unshare -m fails here: {probe.stderr.strip()}"
    return None


def namespace_command(argv: list[str], *, root: Path | None = None,
                      mounts: list[str] = ()) -> list[str]:
    """argv run in a private mount namespace after the shell ``mounts``; in ``root`` (chrooted,
    /proc and /dev bound) if given, in an empty environment (``env -i``) either way."""
    script = ["set -e", *mounts]
    if root is not None:
        r = shlex.quote(str(root))
        script += [f"mount --rbind /proc {r}/proc", f"mount --rbind /dev {r}/dev",
                   f'exec {shlex.quote(_tool("chroot") or "chroot")} {r} /usr/bin/env -i "$@"']
    else:                               # from /: a working folder a tmpfs hides stays open
        script += ["cd /", 'exec /usr/bin/env -i "$@"']
    # the namespace's shell finds mount and chroot in the sbin folders whatever PATH says
    return ["/usr/bin/env", f"PATH={_SYSTEM_PATH}", _tool("unshare") or "unshare", "-m",
            "--propagation", "private", "sh", "-c", "\n".join(script), "sh", *argv]


def run_in(root: Path, argv: list[str], *, env: dict[str, str] = {},
           timeout: float = 600) -> subprocess.CompletedProcess:
    """argv in ``root`` (env -i, then PATH and ``env``), output captured as text."""
    settings = [f"{k}={v}" for k, v in {"PATH": PATH, **env}.items()]
    return subprocess.run(namespace_command(["/usr/bin/env", *settings, *argv], root=root),
                          capture_output=True, text=True, timeout=timeout)


def ensure(name: str, *, build: bool = True, rebuild: bool = False) -> Path:
    """The root ``name``, built first if it is not cached or stale and ``build`` (``rebuild``:
    built again even if cached; the new root replaces the old once complete); else Unavailable."""
    final = path(name)
    if cached(name) and not rebuild:
        return final
    if not build:
        # stale: made by another version of this file
        state = "stale" if final.is_dir() else "not built"
        raise Unavailable(f"the {name} root is {state} (about {ROOTS[name].minutes:g} min to "
                          f"build): python -m tests.roots {name}, as root in the repository")
    if name in _failed:
        raise _failed[name]
    try:
        reason = cannot_build()
        if reason:
            raise Unavailable(reason)
        CACHE.mkdir(parents=True, exist_ok=True)
        with open(CACHE / f".{name}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            if rebuild or not cached(name):     # not built by whoever held the lock before us
                _build(name, final)
    except Unavailable as error:
        _failed[name] = error
        raise
    return final


def _build(name: str, final: Path) -> None:
    spec = ROOTS[name]
    # a folder of a build interrupted earlier is left by its process; remove it
    for stale in [*CACHE.glob(f".{name}.build-*"), *CACHE.glob(f".{name}.old-*")]:
        shutil.rmtree(stale, ignore_errors=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{name}.build-", dir=CACHE))
    try:
        command = [_tool("debootstrap"), "--variant=minbase"]
        if spec.include:
            command.append("--include=" + ",".join(spec.include))
        log = CACHE / f".{name}.log"
        with open(log, "w") as out:
            done = subprocess.run([*command, spec.suite, str(tmp), MIRROR], stdout=out,
                                  stderr=subprocess.STDOUT)
        if done.returncode != 0:
            tail = log.read_text().splitlines()[-5:]
            raise Unavailable(f"debootstrap {spec.suite} failed (log: {log}): " + " | ".join(tail))
        log.unlink()
        for deb in (tmp / "var" / "cache" / "apt" / "archives").glob("*.deb"):
            deb.unlink()                    # the packages debootstrap fetched: 30-60 MB
        if name == "trixie":
            _venv(tmp)
        _check(name, tmp)
        (tmp / "railride-root").write_text(stamp(name))
        tmp.chmod(0o755)                    # mkdtemp made it 0700; it is the root's /
        if final.exists():                  # a rebuild: the old root goes once the new is there
            old = Path(tempfile.mkdtemp(prefix=f".{name}.old-", dir=CACHE))
            os.rename(final, old / name)
            os.rename(tmp, final)
            shutil.rmtree(old)
        else:
            os.rename(tmp, final)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _venv(root: Path) -> None:
    """The trixie venv with fmpy and numpy from PyPI; pip trusts the host's CA bundle."""
    ca = root / "etc" / "railride-host-ca.crt"
    shutil.copyfile(HOST_CA, ca)
    shutil.copyfile("/etc/resolv.conf", root / "etc" / "resolv.conf")
    venv = run_in(root, ["python3.13", "-m", "venv", VENV])
    if venv.returncode != 0:
        raise Unavailable(f"python3.13 -m venv in the trixie root failed: {venv.stderr.strip()}")
    pip = run_in(root, [f"{VENV}/bin/pip", "install", "--no-cache-dir", "-q",
                        "--only-binary=:all:", *PYPI],
                 env={"PIP_CERT": "/" + str(ca.relative_to(root)), "HOME": "/root"})
    if pip.returncode != 0:
        raise Unavailable(f"pip in the trixie root failed: {pip.stderr.strip()[-500:]}")


def _check(name: str, root: Path) -> None:
    """What the tests rely on: bookworm and bullseye have no Python, trixie has python3.13."""
    pythons = sorted(str(p.relative_to(root)) for p in (root / "usr" / "bin").glob("python*"))
    if name in ("bookworm", "bullseye") and pythons:
        raise Unavailable(f"the {name} root has a Python: {pythons}")
    if name == "trixie":
        probe = run_in(root, [f"{VENV}/bin/python", "-c", "import fmpy, numpy"])
        if probe.returncode != 0:
            raise Unavailable(f"the trixie venv cannot import fmpy and numpy: {probe.stderr}")


def size(root: Path) -> int:
    """Bytes on disk (du)."""
    return int(subprocess.run(["du", "-sb", str(root)], capture_output=True, text=True,
                              check=True).stdout.split()[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("names", nargs="+", choices=sorted(ROOTS))
    parser.add_argument("--rebuild", action="store_true", help="build again a root that is cached")
    args = parser.parse_args()
    for name in args.names:
        start = time.monotonic()
        try:
            root = ensure(name, rebuild=args.rebuild)
        except Unavailable as error:
            sys.exit(f"{name}: {error}")
        print(f"{name}: {root}, {time.monotonic() - start:.0f} s, {size(root) / 1e6:.0f} MB")


if __name__ == "__main__":
    main()
