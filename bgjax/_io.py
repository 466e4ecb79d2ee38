"""Writing files safely: whole or not at all, and never over an existing file unless asked."""

import os
import tempfile
from pathlib import Path

__all__ = ["write_atomically"]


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
