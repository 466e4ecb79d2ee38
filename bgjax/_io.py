"""Writing files safely: whole or not at all, and never over an existing file unless asked."""

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path

__all__ = ["replacing_folder", "write_atomically", "write_files_atomically"]


@contextlib.contextmanager
def replacing_folder(out: str | os.PathLike, force: bool) -> Iterator[Path]:
    """A fresh folder beside `out` to write a report into; when the block ends without an
    error it replaces `out`, else it is removed and `out` is left as it was.

    An existing `out` raises `FileExistsError` unless `force`. The folder it replaces is
    moved aside under a fresh name first and removed last (a fixed name, left behind by a
    crash, would block every later `force`), so an interrupted write leaves the old folder or
    the new one, never a mix."""
    out = Path(out)
    if out.exists() and not force:
        raise FileExistsError(
            f"output folder {out} exists; pass force=True (--force on the command line) to "
            "replace it"
        )
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    except OSError as error:
        raise _unwritable(out, error) from None
    aside = None
    try:
        yield tmp
        if out.exists():
            aside = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))
            os.replace(out, aside / out.name)
        os.replace(tmp, out)
    except BaseException:
        if aside is not None and (aside / out.name).exists():  # moved aside: put it back
            os.replace(aside / out.name, out)
        shutil.rmtree(tmp, ignore_errors=True)
        if aside is not None:
            shutil.rmtree(aside, ignore_errors=True)
        raise
    if aside is not None:
        shutil.rmtree(aside, ignore_errors=True)


def write_atomically(target: Path, content: bytes, overwrite: bool) -> None:
    """Write `content` to `target` through a temporary file in the same folder, moved into
    place (`os.replace`), so a reader never sees half a file and an interrupted write leaves
    nothing behind.

    **Arguments:**

    - `target`: the file to write.
    - `content`: its bytes.
    - `overwrite`: replace an existing `target`; without it an existing file (even one that
        appears while this call writes) raises `FileExistsError` and is left as it was.
    """
    write_files_atomically({Path(target): content}, overwrite)


def _unwritable(target: Path, error: OSError) -> OSError:
    """The error of a folder that cannot be written, naming what was to be written there
    (the system's error names a temporary file the user never asked for)."""
    message = f"cannot write {target}: {error.strerror or error} (in {target.parent})"
    return type(error)(error.errno, message) if error.errno is not None else type(error)(message)


def _keep_aside(target: Path) -> str:
    """A second name for `target`'s current content, beside it: a hard link, or a copy where
    the file system has none."""
    fd, aside = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".old")
    os.close(fd)
    try:
        os.unlink(aside)
        try:
            os.link(target, aside)
        except OSError:
            shutil.copy2(target, aside)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(aside)
        raise
    return aside


def _refuse(target: Path):
    return FileExistsError(f"{target} exists; refusing to overwrite it (pass overwrite=True).")


def write_files_atomically(contents: Mapping[Path, bytes], overwrite: bool) -> None:
    """Write several files as one: every file's new content, or (after an error at any point)
    every file as it was, so a data file and its sidecar never mix two saves.

    Each content goes to a temporary file beside its target first (written and synced); only
    then are the targets replaced, in order, each in one rename (so a target is never
    missing), its old content kept under a second name (a hard link, else a copy), put back
    if a later step fails and removed when all are in place.

    **Arguments:**

    - `contents`: target path → its bytes.
    - `overwrite`: replace existing targets; without it any existing target (even one that
        appears while this call writes) raises `FileExistsError`, and nothing is written.
    """
    contents = {Path(t): c for t, c in contents.items()}
    if not overwrite:
        for target in contents:
            if target.exists():
                raise _refuse(target)
    temporaries: dict[Path, str] = {}
    placed: list[tuple[Path, str | None]] = []  # (target, where its old file was moved)
    try:
        for target, content in contents.items():
            try:
                fd, temporary = tempfile.mkstemp(
                    dir=target.parent, prefix=f".{target.name}.", suffix=".tmp"
                )
            except OSError as error:
                raise _unwritable(target, error) from None
            temporaries[target] = temporary
            with os.fdopen(fd, "wb") as file:
                file.write(content)
                file.flush()
                os.fsync(file.fileno())
            os.chmod(temporary, 0o644)  # mkstemp's 0600 is meant for secrets, not data
        for target, temporary in temporaries.items():
            if overwrite:
                # The old file kept under a second name (a hard link, else a copy), then the
                # new one renamed over it in one step: the target is never missing.
                aside = _keep_aside(target) if target.exists() else None
                placed.append((target, aside))
                os.replace(temporary, target)
                continue
            try:
                # a hard link fails if the target appeared meanwhile: never clobber a file
                os.link(temporary, target)
            except FileExistsError:
                raise _refuse(target) from None
            except OSError:  # a file system without hard links
                if target.exists():
                    raise _refuse(target) from None
                os.replace(temporary, target)
            placed.append((target, None))
    except BaseException:
        for target, aside in reversed(placed):  # back as it was, as far as it goes
            with contextlib.suppress(OSError):
                if aside is None:
                    target.unlink(missing_ok=True)
                elif target.exists() and os.path.samefile(aside, target):
                    os.unlink(aside)  # not replaced yet (a rename onto its own link is a no-op)
                else:
                    os.replace(aside, target)
        raise
    else:
        for _, aside in placed:
            if aside is not None:
                with contextlib.suppress(OSError):
                    os.unlink(aside)
    finally:
        for temporary in temporaries.values():
            if os.path.exists(temporary):
                os.unlink(temporary)
