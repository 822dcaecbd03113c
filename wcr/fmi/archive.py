"""Reading a zip archive one did not write (an FMU, or an SSP through wcr.cosim.ssp_read) under
caps, member by member.

* **Members.** Each member's own name must be relative (no ``..``, no absolute or drive name, no
  backslash or NUL), not encrypted, and a regular file or a folder (a symbolic link or device
  member is refused); a name twice, more than MAX_MEMBERS members, or a name that is both a file
  and a folder of others are refused.
* **Sizes.** Every member is read with a cap on its size (MAX_XML for XML, MAX_TOTAL for
  everything read and written from one archive together) and a cap on its compression ratio
  (MAX_RATIO for members above RATIO_FLOOR bytes), counted on the bytes actually inflated, not on
  what the zip directory claims.
* **FMUs.** Of an FMU only what it needs to run here is written (:func:`needed`): its
  modelDescription.xml, its binaries for this platform and its resources, into a private folder.

Every refusal is an :class:`ArchiveError` (a ValueError, unless a caller's own class is given:
the co-simulation layer's CosimError) of one line naming the archive and the member.
"""
from __future__ import annotations

import io
import os
import stat
import zipfile
from pathlib import Path, PurePosixPath

MAX_XML = 16 * 2 ** 20          # bytes of one XML document
MAX_TOTAL = 512 * 2 ** 20       # bytes read from the archive and written to disk, together
MAX_RATIO = 200.0               # inflated / compressed size of one member ...
RATIO_FLOOR = 2 ** 20           # ... above this many inflated bytes
MAX_MEMBERS = 10_000            # members of the archive or of one FMU


class ArchiveError(ValueError):
    """An archive refused, in one line."""


def check_member_name(info: zipfile.ZipInfo, where: str, error=ArchiveError) -> None:
    """A member's own name: relative, no '..', no backslash or NUL (every member of an archive)."""
    name = info.filename
    if "\\" in name or "\0" in name or name.startswith("/") or (len(name) > 1 and name[1] == ":") \
            or ".." in PurePosixPath(name).parts:
        raise error(f"{where}: member {name!r} is not a relative name inside the archive: refused")


def check_member_info(info: zipfile.ZipInfo, where: str, error=ArchiveError) -> None:
    """A member's own name and kind: relative, no '..', a regular file or a folder (no link), not
    encrypted (a member that is read or written)."""
    check_member_name(info, where, error)
    name = info.filename
    if info.flag_bits & 0x1:
        raise error(f"{where}: member {name!r} is encrypted: refused (SSP and FMU archives are not)")
    mode = info.external_attr >> 16
    if mode and stat.S_ISLNK(mode):
        raise error(f"{where}: member {name!r} is a symbolic link: refused")
    if stat.S_IFMT(mode) and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)):
        raise error(f"{where}: member {name!r} is not a regular file: refused")


class Budget:
    """Bytes left to read and write from one archive (MAX_TOTAL); ``error`` is the class of the
    refusals of everything read under it."""
    error = ArchiveError

    def __init__(self, total=None):
        self.left = MAX_TOTAL if total is None else total

    def take(self, n, where):
        self.left -= n
        if self.left < 0:
            raise self.error(f"{where}: the files exceed {MAX_TOTAL // 2 ** 20} MiB unpacked: refused")


def read_member(z: zipfile.ZipFile, info: zipfile.ZipInfo, where: str, limit: int, budget: Budget, sink=None):
    """The member's bytes (or, with ``sink``, written to it), inflated in chunks under the caps."""
    chunks, total = [], 0
    with z.open(info) as f:
        while True:
            chunk = f.read(1 << 16)
            if not chunk:
                break
            total += len(chunk)
            if total > limit:
                raise budget.error(f"{where}: {info.filename!r} is larger than {limit // 2 ** 20} MiB unpacked: refused")
            if total > RATIO_FLOOR and total > MAX_RATIO * max(info.compress_size, 1):
                raise budget.error(f"{where}: {info.filename!r} inflates more than {MAX_RATIO:g} times "
                                   f"({info.compress_size} bytes compressed): refused as a zip bomb")
            budget.take(len(chunk), where)
            if sink is None:
                chunks.append(chunk)
            else:
                sink.write(chunk)
    return b"".join(chunks) if sink is None else None


class Archive:
    """A zip archive (an SSP or an FMU: a path or its bytes) opened for reading single members
    under the caps; its refusals are ``budget.error``'s.

    Every member's name is checked. ``checked`` (a predicate on the member's name; default: every
    member) says which members are checked whole at once, their kind (no link, no device, not
    encrypted) and that no name is given twice or as both a file and a folder: an FMU's members
    that are never read or written (its sources, documentation, other platforms' binaries) are
    only checked when read, as fmpy's extract accepted them."""
    budget_class = Budget

    def __init__(self, path_or_bytes, where: str, budget: Budget | None = None, checked=None):
        self.where = where
        self.budget = budget or self.budget_class(MAX_TOTAL)
        self.checked = checked or (lambda name: True)
        error = self.budget.error
        try:
            self.zip = zipfile.ZipFile(path_or_bytes if not isinstance(path_or_bytes, bytes)
                                       else io.BytesIO(path_or_bytes))
        except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError) as exc:
            raise error(f"{where}: not a zip archive ({exc})") from None
        try:
            self._index(self.zip.infolist(), where, error)
        except BaseException:
            self.zip.close()
            raise

    def _index(self, infos, where, error):
        if len(infos) > MAX_MEMBERS:
            raise error(f"{where}: {len(infos)} members (more than {MAX_MEMBERS}): refused")
        self.members, self.used, self.twice = {}, set(), set()
        for info in infos:
            name = "/".join(p for p in info.filename.split("/") if p not in ("", "."))
            if self.checked(name):
                check_member_info(info, where, error)
            else:
                check_member_name(info, where, error)
            if name in self.members and not (info.is_dir() and self.members[name].is_dir()):
                if self.checked(name):
                    raise error(f"{where}: member {name!r} appears twice: refused")
                self.twice.add(name)
            self.members[name] = info
        folders = {"/".join(name.split("/")[:i]) for name in self.members for i in range(1, name.count("/") + 1)}
        for name in sorted(folders):
            if name in self.members and not self.members[name].is_dir():
                if self.checked(name):
                    raise error(f"{where}: member {name!r} is both a file and a folder of other members: refused")
                self.twice.add(name)

    def info(self, name: str, what: str) -> zipfile.ZipInfo:
        info = self.members.get(name)
        if info is None or info.is_dir():
            raise self.budget.error(f"{what}: {self.where} has no member {name!r}")
        if not self.checked(name):            # checked whole when it is read
            check_member_info(info, self.where, self.budget.error)
            if name in self.twice:
                raise self.budget.error(f"{self.where}: member {name!r} appears twice: refused")
        return info

    def read(self, name: str, what: str, limit: int = MAX_TOTAL) -> bytes:
        self.used.add(name)
        info = self.info(name, what)
        try:
            return read_member(self.zip, info, f"{self.where}", limit, self.budget)
        except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError, RuntimeError) as exc:
            if isinstance(exc, self.budget.error):
                raise
            raise self.budget.error(f"{self.where}: member {name!r} cannot be read ({exc})") from None

    def close(self):
        self.zip.close()


def needed(name: str) -> bool:
    """Whether an FMU member is needed to run it here: its modelDescription.xml, its binaries for
    this platform and its resources (not its sources, documentation or other platforms' binaries)."""
    import fmpy
    return name == "modelDescription.xml" or name.startswith(("resources/", f"binaries/{fmpy.platform}/"))


def unpack_fmu(data, where: str, folder: Path, budget: Budget) -> bytes:
    """Write what the FMU ``data`` (its bytes, or its file) needs to run here (:func:`needed`)
    member by member into ``folder`` (new, private); return its modelDescription.xml. Refusals are
    ``budget.error``'s."""
    error = budget.error
    fmu = Archive(data, where, budget, checked=needed)
    try:
        if "modelDescription.xml" not in fmu.members:
            raise error(f"{where}: not an FMU (no modelDescription.xml)")
        for name, info in fmu.members.items():
            if not needed(name):
                continue
            target = folder.joinpath(*name.split("/"))
            try:
                if info.is_dir():
                    target.mkdir(parents=True, exist_ok=True)
                    continue
                target.parent.mkdir(parents=True, exist_ok=True)
                with open(target, "xb") as sink:
                    read_member(fmu.zip, info, where, MAX_TOTAL, budget, sink)
            except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError, RuntimeError) as exc:
                if isinstance(exc, error):
                    raise
                raise error(f"{where}: member {name!r} cannot be unpacked ({exc})") from None
            mode = info.external_attr >> 16
            os.chmod(target, 0o700 if mode & 0o111 else 0o600)
        return (folder / "modelDescription.xml").read_bytes()
    finally:
        fmu.close()


def unpack_fmu_file(fmu: Path, folder: Path) -> None:
    """:func:`unpack_fmu` for an FMU file outside an SSP (wcr.fmi.runner.unpack: ``wcr simulate``,
    the sweeps), under a budget of its own (MAX_TOTAL); an ArchiveError (a ValueError) in one line
    for an FMU refused."""
    unpack_fmu(str(fmu), str(fmu), Path(folder), Budget(MAX_TOTAL))
