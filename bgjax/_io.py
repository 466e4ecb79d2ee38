"""Writing files safely: whole or not at all, and never over an existing file unless asked."""

import contextlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["replacing_folder", "write_atomically"]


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
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        yield tmp
        if out.exists():
            aside = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))
            os.replace(out, aside / out.name)
            os.replace(tmp, out)
            shutil.rmtree(aside, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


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
    fd, temporary = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as file:
            file.write(content)
            file.flush()
            os.fsync(file.fileno())
        os.chmod(temporary, 0o644)  # mkstemp's 0600 is meant for secrets, not data
        if overwrite:
            os.replace(temporary, target)
            return
        try:
            # a hard link fails if the target appeared meanwhile: never clobber a file
            os.link(temporary, target)
        except FileExistsError:
            raise FileExistsError(
                f"{target} exists; refusing to overwrite it (pass overwrite=True)."
            ) from None
        except OSError:  # a file system without hard links
            if target.exists():
                raise FileExistsError(
                    f"{target} exists; refusing to overwrite it (pass overwrite=True)."
                ) from None
            os.replace(temporary, target)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)
