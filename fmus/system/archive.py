"""The system's zip files: written reproducibly and atomically, read without leaving the
archive, and put in place as a pair (both or none).

    write_zip(out, [("SystemStructure.ssd", b"..."), ("resources/Law.fmu", Path(...))])
    member = archive_member(zf, source, "FxNTSMC.ssp: component 'law'")  # refuses ../x
    replace_together([(tmp_ssp, final_ssp), (tmp_fmu, final_fmu)])

write_zip: the members sorted by name (the `first` ones leading), every entry dated
1980-01-01 00:00 with mode 0644 (0755 in a binaries/ folder), deflated; two writes of the same
members give the same bytes, as the law FMUs (fmus/build.py). The file is written through
filerules.atomic_output: a temporary beside it, the umask honoured, one rename.

archive_member: a `source` of an SSD names a member of the archive; one that would leave
the archive's folder when extracted (absolute, `..`, a drive letter, a backslash, a NUL) or
a member that is a symbolic link is refused with SystemSpecError naming it, before anything
is written; so is a source with an empty or "." segment ("a//b", "a/./b", "a/", "."), one
spelling per file. distinct_targets: no source inside another, none equal to another but
for case.
"""

from __future__ import annotations

import glob
import os
import re
import shutil
import stat
import zipfile
from pathlib import Path, PurePosixPath

from filerules import TEMP_NAME, atomic_output, create_temp
from fmus.system.model import SystemSpecError

ZIP_DATE = (1980, 1, 1, 0, 0, 0)        # the earliest a zip entry can carry
_DRIVE = re.compile(r"[A-Za-z]:")


def write_zip(out: str | Path, members: list[tuple[str, bytes | Path]], *,
              first: tuple[str, ...] = ()) -> Path:
    """Write the (arcname, bytes or file) members to `out`, reproducibly and atomically."""
    out = Path(out)
    order = sorted(members, key=lambda m: (m[0] not in first,
                                           first.index(m[0]) if m[0] in first else 0, m[0]))
    names = [n for n, _ in order]
    if len(set(names)) != len(names):
        raise ValueError(f"{out.name}: a member name is given twice")
    with atomic_output(out) as tmp, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        for arcname, data in order:
            info = zipfile.ZipInfo(arcname, date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3              # unix: the mode bits below are read
            mode = 0o755 if "binaries" in PurePosixPath(arcname).parts else 0o644
            info.external_attr = (stat.S_IFREG | mode) << 16
            zf.writestr(info, data.read_bytes() if isinstance(data, Path) else data)
    return out


def leaves_archive(source: str | None) -> str | None:
    """Why `source`, extracted under a folder, would land outside it (None: it would not)."""
    if not source:
        return "it is empty"
    if "\x00" in source:
        return "it holds a NUL character"
    if "\\" in source:
        return "it holds a backslash"
    if source.startswith("/"):
        return "it is an absolute path"
    if _DRIVE.match(source):
        return "it starts with a drive letter"
    parts = source.split("/")
    if ".." in parts:
        return "it climbs out with '..'"
    # "a//b", "a/./b", "a/" and "." name a folder or the file of another spelling: one
    # spelling per file, so that two sources are one file exactly when they are equal
    if "" in parts or "." in parts:
        return "it has an empty or '.' path segment"
    return None


def distinct_targets(infos, where: str) -> None:
    """SystemSpecError if one member would be written where another's folder goes
    ("resources/Plant.fmu" and "resources/Plant.fmu/x.fmu"), or two different member names
    would be written to one file (on a file system that folds case)."""
    names = {i.filename for i in infos}
    folded: dict[str, str] = {}
    for name in sorted(names):
        for parent in PurePosixPath(name).parents:
            if str(parent) in names:
                raise SystemSpecError(f"{where}: source {name!r} lies inside source "
                                      f"{str(parent)!r}, a file; refused")
        other = folded.setdefault(name.casefold(), name)
        if other != name:
            raise SystemSpecError(f"{where}: sources {other!r} and {name!r} differ only in "
                                  f"case (one file where case is folded); refused")


def archive_member(zf: zipfile.ZipFile, source: str | None, where: str) -> zipfile.ZipInfo:
    """The member `source` names; SystemSpecError if it is missing, would leave the
    archive's folder, or is a symbolic link."""
    reason = leaves_archive(source)
    if reason is not None:
        raise SystemSpecError(f"{where}: source {source!r} leaves the archive's folder "
                              f"({reason}); refused")
    try:
        info = zf.getinfo(source)
    except KeyError:
        raise SystemSpecError(f"{where}: {source} is missing from the archive") from None
    if stat.S_ISLNK(info.external_attr >> 16):
        raise SystemSpecError(f"{where}: source {source!r} is a symbolic link in the "
                              f"archive; refused")
    return info


def extract_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, workdir: Path) -> Path:
    """Write the (checked) member under `workdir`; its path, which stays inside it."""
    root = workdir.resolve()
    target = (root / info.filename).resolve()
    if not target.is_relative_to(root):     # e.g. a folder of workdir that is a link
        raise SystemSpecError(f"{info.filename}: would be written to {target}, outside "
                              f"{root}; refused")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(zf.read(info))
    except OSError as exc:              # e.g. a folder of that name already there
        raise SystemSpecError(f"{info.filename}: cannot be written to {target}: "
                              f"{exc.strerror or exc}; refused") from None
    return target


PREVIOUS_NAME = ".{name}.{token}.previous"


def leftovers(folder: Path, names: list[str], work_prefix: str) -> list[Path]:
    """What an interrupted build leaves in `folder` (a SIGKILL between two renames of
    replace_together, or before its cleanup): the hidden `.previous` links and temporaries
    of the files `names`, and the build's own working folders (`work_prefix`*)."""
    found = [p for n in names for pattern in (PREVIOUS_NAME, TEMP_NAME)
             for p in folder.glob(pattern.format(name=glob.escape(n), token="*"))]
    found += [p for p in folder.glob(glob.escape(work_prefix) + "*") if p.is_dir()]
    return sorted(found)


def replace_together(pairs: list[tuple[Path, Path]]) -> None:
    """Rename every (temporary, final) pair, both or none on any error: if a rename fails,
    the finals already renamed get their previous file back (or are removed if there was
    none). A crash between two renames leaves a mixed pair and the `.previous` links
    (`leftovers` finds them; the next build replaces the pair and removes them)."""
    backups: list[tuple[Path, Path | None]] = []
    try:
        for _, final in pairs:
            if final.exists():
                keep, fd = create_temp(final, pattern=PREVIOUS_NAME)
                os.close(fd)
                os.unlink(keep)
                try:
                    os.link(final, keep)        # the previous file stays reachable
                except OSError:                 # a file system without hard links
                    shutil.copy2(final, keep)
                backups.append((final, keep))
            else:
                backups.append((final, None))
        done: list[int] = []
        try:
            for i, (tmp, final) in enumerate(pairs):
                os.replace(tmp, final)
                done.append(i)
        except BaseException:
            for i in reversed(done):
                final, keep = backups[i]
                if keep is None:
                    final.unlink(missing_ok=True)
                else:
                    os.replace(keep, final)
            raise
    finally:
        for _, keep in backups:
            if keep is not None:
                keep.unlink(missing_ok=True)
