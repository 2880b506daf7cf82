"""The user's files under the root folder: safe paths, listing, writing uploads."""

from __future__ import annotations

import os
import tempfile
from collections.abc import AsyncIterator
from pathlib import Path, PurePosixPath

from lipro_web.config import KINDS
from lipro_web.errors import BadRequest, Conflict, NotFound, TooLarge


def safe_path(root: Path, rel: str) -> Path:
    """``root/rel`` for a relative path that stays inside ``root``; BadRequest otherwise."""
    if not rel or "\x00" in rel:
        raise BadRequest(f"file path {rel!r}: give a path relative to the files folder")
    if "\\" in rel or rel.startswith("/") or (len(rel) > 1 and rel[1] == ":"):
        raise BadRequest(f"file path {rel!r}: absolute paths are refused; give a relative path")
    parts = PurePosixPath(rel).parts
    if ".." in parts:
        raise BadRequest(f"file path {rel!r}: '..' is refused; paths stay inside the files folder")
    if any(p.startswith(".") for p in parts):
        raise BadRequest(f"file path {rel!r}: hidden names (starting with '.') are refused")
    base = root.resolve()
    path = base.joinpath(*parts)
    real = path.resolve()
    if real != base and base not in real.parents:
        raise BadRequest(f"file path {rel!r}: it leads out of the files folder (a symlink)")
    return path


def info(root: Path, path: Path) -> dict:
    """``{path, kind, size, modified}`` of a file under ``root``."""
    st = path.stat()
    return {
        "path": path.relative_to(root.resolve()).as_posix(),
        "kind": KINDS.get(path.suffix.lower(), "other"),
        "size": st.st_size,
        "modified": round(st.st_mtime, 3),
    }


def listing(root: Path) -> list[dict]:
    """Every file under ``root`` (not hidden ones, nothing behind a symlink leaving it)."""
    base = root.resolve()
    out = []
    for folder, dirs, names in os.walk(base):
        dirs[:] = sorted(d for d in dirs if not d.startswith("."))
        for name in sorted(names):
            if name.startswith("."):
                continue
            path = Path(folder) / name
            real = path.resolve()
            if base in real.parents and real.is_file():
                out.append(info(base, path))
    return out


def existing(root: Path, rel: str) -> Path:
    path = safe_path(root, rel)
    if not path.is_file():
        raise NotFound(f"no file {rel!r} in the files folder")
    return path


async def save(root: Path, rel: str, chunks: AsyncIterator[bytes], limit: int) -> tuple[dict, bool]:
    """Write ``chunks`` to ``rel`` (atomically, via a temporary file); (info, created)."""
    path = safe_path(root, rel)
    if path.is_dir():
        raise Conflict(f"file path {rel!r} is a folder")
    path.parent.mkdir(parents=True, exist_ok=True)
    created = not path.exists()
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".upload-")
    size = 0
    try:
        with os.fdopen(fd, "wb") as fh:
            async for chunk in chunks:
                size += len(chunk)
                if size > limit:
                    raise TooLarge(too_large(limit))
                fh.write(chunk)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return info(root, path), created


def too_large(limit: int) -> str:
    return f"the upload is larger than the server's limit of {limit / 1e6:g} MB (--max-upload)"


def move(root: Path, rel: str, to: str) -> dict:
    src = existing(root, rel)
    dst = safe_path(root, to)
    if dst.exists():
        raise Conflict(f"file {to!r} exists already; delete it first or choose another name")
    dst.parent.mkdir(parents=True, exist_ok=True)
    src.rename(dst)
    return info(root, dst)


def delete(root: Path, rel: str) -> None:
    path = safe_path(root, rel)
    if path.is_dir():
        try:
            path.rmdir()
        except OSError:
            raise Conflict(f"folder {rel!r} is not empty") from None
        return
    if not path.is_file():
        raise NotFound(f"no file {rel!r} in the files folder")
    path.unlink()
