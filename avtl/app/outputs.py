"""Outputs that are complete or absent.

A command never writes into its ``--out`` folder directly. It builds everything in a hidden temporary folder
beside it (``.NAME.tmp-XXXX``) and renames that folder into place at the end, so a command that fails leaves
no ``--out`` and no temporary files, and an earlier run's folder is replaced whole or not at all (never a
new ``decisions.csv`` beside an old ``summary.json``). On Ctrl-C a long command may instead keep what it has
with :meth:`OutputFolder.commit_partial`: the folder is renamed into place with a ``PARTIAL.json`` marker
saying why, which files are there and how far it got.

Rules (:func:`check_out_folder`), checked before any work starts:

- ``--out`` naming an existing regular file is an error (``--out`` is always a folder);
- a non-empty ``--out`` is refused unless ``overwrite=True`` (``--overwrite``);
- even with ``--overwrite``, never the working directory, ``$HOME``, ``/``, a folder above any of them, or a
  folder holding one of the command's inputs.

Single model files (``--out MODEL.onnx`` and its ``MODEL.json``) go through :class:`StagedFiles`: written
under temporary names in the same folder and moved into place together at the end.

Use::

    with OutputFolder(args.out, overwrite=args.overwrite, inputs=[video]) as out:
        write(out.path / "decisions.csv")    # out.path is the temporary folder
    # here args.out holds the complete result; on an exception nothing was left behind

This module's names and signatures are stable API for every command (run, demo, evaluate, benchmark, train).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterable, Sequence
from pathlib import Path

PARTIAL_MARKER = "PARTIAL.json"


class OutputError(ValueError):
    """An ``--out`` that cannot be used; the message says what to do instead."""


def _resolved(p: str | os.PathLike) -> Path:
    return Path(p).expanduser().resolve()


def _is_within(child: Path, parent: Path) -> bool:
    try:
        child.relative_to(parent)
        return True
    except ValueError:
        return False


def protected_folders(inputs: Iterable[str | os.PathLike] = ()) -> list[tuple[Path, str]]:
    """Folders an ``--out`` may never replace, each with its name for the error: cwd, $HOME, ``/`` and the
    inputs (and their folders)."""
    found = [
        (Path.cwd().resolve(), "the working directory"),
        (Path.home().resolve(), "the home folder"),
        (Path("/").resolve(), "the root folder"),
    ]
    for item in inputs:
        p = _resolved(item)
        found.append((p.parent, f"the folder of the input {item}"))
        found.append((p, f"the input {item}"))
    return found


def folder_is_empty(p: Path) -> bool:
    return p.is_dir() and next(p.iterdir(), None) is None


def _remove_created(folders: Sequence[Path]) -> None:
    """Remove the folders a failed command created, deepest first; a folder something else filled stays."""
    for q in reversed(folders):
        try:
            q.rmdir()
        except OSError:
            pass


def _move_contents(src_dir: Path, dest_dir: Path) -> dict[Path, Path]:
    """Move every entry of ``src_dir`` into ``dest_dir`` (same file system: renames); returns old -> new."""
    moved = {}
    for src in sorted(src_dir.iterdir()):
        dst = dest_dir / src.name
        os.replace(src, dst)
        moved[src] = dst
    return moved


def check_out_folder(
    out: str | os.PathLike,
    *,
    overwrite: bool = False,
    inputs: Sequence[str | os.PathLike] = (),
    option: str = "--out",
) -> Path:
    """Validate an output folder before any work starts; returns it resolved. Raises :class:`OutputError`."""
    if out is None:
        raise OutputError(f"{option} is required")
    raw = Path(out).expanduser()
    p = raw.resolve()
    if p.exists() and not p.is_dir():
        raise OutputError(
            f"{option} {raw}: is an existing file; {option} must be a folder (give a new folder name)"
        )
    for parent in p.parents:
        if parent.exists() and not parent.is_dir():
            raise OutputError(f"{option} {raw}: {parent} is a file, not a folder")
    # A folder at or above cwd, $HOME or an input would delete them when replaced: never allowed.
    for guard, name in protected_folders(inputs):
        if _is_within(guard, p):  # even an empty cwd: replacing it would strand the shell in a deleted folder
            where = "is" if p == guard else "contains"
            raise OutputError(f"{option} {raw}: {where} {name}, which is never replaced; give a new folder")
    if p.is_dir() and not folder_is_empty(p) and not overwrite:
        raise OutputError(
            f"{option} {raw}: folder is not empty; pass --overwrite to replace it, or give a new folder"
        )
    return p


def check_not_inside(
    path: str | os.PathLike, folder: str | os.PathLike, what: str, option: str = "--out"
) -> None:
    """Refuse ``path`` inside ``folder`` (e.g. a retrained model written over the shipped ``models/``)."""
    p, f = _resolved(path), _resolved(folder)
    if _is_within(p, f):
        raise OutputError(f"{option} {path}: inside {what} ({f}); write the new model somewhere else")


class OutputFolder:
    """Build a command's outputs in a temporary sibling folder and rename it to ``out`` when complete.

    ``path`` is the folder to write into while the command runs. Leaving the ``with`` block normally commits
    (renames into place, replacing an earlier folder only when ``overwrite``); an exception discards the
    temporary folder (and any parent folders this object created), unless :meth:`commit_partial` ran first.
    """

    def __init__(
        self,
        out: str | os.PathLike,
        *,
        overwrite: bool = False,
        inputs: Sequence[str | os.PathLike] = (),
        option: str = "--out",
    ) -> None:
        self.final = check_out_folder(out, overwrite=overwrite, inputs=inputs, option=option)
        self.given = Path(out)
        self.overwrite = overwrite
        self._created_parents: list[Path] = []
        self.path: Path | None = None
        self.state = "new"  # new -> open -> committed | partial | discarded

    # --- lifecycle
    def open(self) -> Path:
        missing = [q for q in reversed(self.final.parents) if not q.exists()]
        for q in missing:
            q.mkdir()
            self._created_parents.append(q)
        self.path = Path(tempfile.mkdtemp(prefix=f".{self.final.name}.tmp-", dir=self.final.parent))
        self.state = "open"
        return self.path

    def adopt(self, staging: str | os.PathLike) -> Path:
        """Open on the temporary folder an interrupted earlier run left (:meth:`keep`), to finish it."""
        staging = Path(staging)
        if staging.parent.resolve() != self.final.parent or not staging.name.startswith(
            f".{self.final.name}.tmp-"
        ):
            raise OutputError(f"{staging} is not a temporary folder of {self.given}")
        self.path = staging
        self.state = "open"
        return self.path

    def leftovers(self) -> list[Path]:
        """Temporary folders of earlier runs into this ``out`` that were kept, newest first."""
        found = [p for p in self.final.parent.glob(f".{self.final.name}.tmp-*") if p.is_dir()]
        return sorted(found, key=lambda p: p.stat().st_mtime, reverse=True)

    def keep(self) -> Path:
        """Leave the temporary folder as it is (not renamed, not removed), for a later :meth:`adopt`."""
        assert self.path is not None
        self.state = "kept"
        return self.path

    def __enter__(self) -> OutputFolder:
        if self.path is None:
            self.open()
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if self.state == "open":
            if exc_type is None:
                self.commit()
            else:
                self.discard()
        return False

    def _move_into_place(self) -> Path:
        assert self.path is not None
        old = None
        if self.final.exists():
            if folder_is_empty(self.final):
                self.final.rmdir()
            else:
                # Checked again here: another process may have filled the folder while we worked.
                if not self.overwrite:
                    raise OutputError(
                        f"--out {self.given}: folder became non-empty while running; nothing written"
                    )
                old = Path(tempfile.mkdtemp(prefix=f".{self.final.name}.old-", dir=self.final.parent))
                os.replace(self.final, old / "previous")
        os.replace(self.path, self.final)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
        self.path = self.final
        return self.final

    def commit(self) -> Path:
        """Rename the complete result into place; returns the final folder."""
        final = self._move_into_place()
        self.state = "committed"
        return final

    def commit_partial(self, reason: str, files: Sequence[str] = (), **progress) -> Path:
        """Keep an incomplete result, labelled: writes ``PARTIAL.json`` (reason, files, any ``progress``
        fields such as ``decided_up_to_s``) and renames the folder into place."""
        assert self.path is not None
        marker = {"partial": True, "reason": reason, "files": sorted(files), **progress}
        (self.path / PARTIAL_MARKER).write_text(json.dumps(marker, indent=2) + "\n")
        final = self._move_into_place()
        self.state = "partial"
        return final

    def discard(self) -> None:
        """Remove the temporary folder and the parent folders this object made; ``final`` is untouched."""
        if self.path is not None and self.path != self.final:
            shutil.rmtree(self.path, ignore_errors=True)
        _remove_created(self._created_parents)
        self.state = "discarded"


class StagedFiles:
    """Write a few files (a model and its manifest) under temporary names and move them into place together.

    ``stage(final_path)`` returns the temporary path to write; leaving the ``with`` block normally moves each
    into place (``os.replace``, same folder, so each move is atomic); an exception deletes them. Existing
    targets are refused up front unless ``overwrite``.
    """

    def __init__(self, *, overwrite: bool = False, option: str = "--out") -> None:
        self.overwrite = overwrite
        self.option = option
        self._staged: list[tuple[Path, Path]] = []
        self._created_parents: list[Path] = []

    def check(self, final: str | os.PathLike) -> Path:
        p = Path(final)
        if p.exists() and p.is_dir():
            raise OutputError(f"{self.option} {p}: is a folder; name the file to write (e.g. MODEL.onnx)")
        if p.exists() and not self.overwrite:
            raise OutputError(f"{self.option} {p}: exists; pass --overwrite to replace it")
        return p

    def stage(self, final: str | os.PathLike) -> Path:
        p = self.check(final)
        for q in reversed(p.parents):
            if not q.exists():
                q.mkdir()
                self._created_parents.append(q)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.tmp-", suffix=p.suffix, dir=p.parent)
        os.close(fd)
        self._staged.append((Path(tmp), p))
        return Path(tmp)

    def __enter__(self) -> StagedFiles:
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            for tmp, final in self._staged:
                os.replace(tmp, final)
        else:
            for tmp, _ in self._staged:
                tmp.unlink(missing_ok=True)
            _remove_created(self._created_parents)
        return False


class StagedModel:
    """Train a model into a hidden temporary folder beside ``final`` and move its files into place at the end.

    ``path`` (``TMP/MODEL.onnx``) is what the trainer writes; everything it puts beside it (``MODEL.json``,
    the manifest, which records the file name, so the name must not change) moves to ``final``'s folder
    when the ``with`` block ends normally. An exception leaves nothing behind. ``final`` and its manifest
    must not exist unless ``overwrite``; a folder is refused (``--out`` names the one model file).
    """

    def __init__(self, final: str | os.PathLike, *, overwrite: bool = False, option: str = "--out") -> None:
        if final is None:
            raise OutputError(f"{option} is required: name the MODEL.onnx file to write")
        p = Path(final).expanduser()
        if p.is_dir():
            raise OutputError(
                f"{option} {p}: is a folder; name the model file to write (e.g. {p}/model.onnx)"
            )
        if p.suffix.lower() != ".onnx":
            p = p.with_suffix(".onnx")
        for parent in p.parents:
            if parent.exists() and not parent.is_dir():
                raise OutputError(f"{option} {final}: {parent} is a file, not a folder")
        for target in (p, p.with_suffix(".json")):
            if target.exists() and not overwrite:
                raise OutputError(f"{option} {final}: {target} exists; pass --overwrite to replace it")
        self.final = p
        self.overwrite = overwrite
        self._created_parents: list[Path] = []
        self._tmpdir: Path | None = None
        self.path: Path | None = None
        self.moved: dict[Path, Path] = {}

    def __enter__(self) -> StagedModel:
        for q in reversed(self.final.parents):
            if not q.exists():
                q.mkdir()
                self._created_parents.append(q)
        self._tmpdir = Path(tempfile.mkdtemp(prefix=f".{self.final.stem}.tmp-", dir=self.final.parent))
        self.path = self._tmpdir / self.final.name
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        assert self._tmpdir is not None
        try:
            if exc_type is None:
                self.moved = _move_contents(self._tmpdir, self.final.parent)
        finally:
            shutil.rmtree(self._tmpdir, ignore_errors=True)
            if exc_type is not None:
                _remove_created(self._created_parents)
        return False

    def relocate(self, p: str | os.PathLike) -> Path:
        """Where a file the trainer reported (inside the temporary folder) ended up."""
        p = Path(p)
        return self.moved.get(
            p, self.final.parent / p.name if self._tmpdir and p.parent == self._tmpdir else p
        )


class StagedDir:
    """Write a few named files into an existing or new folder, all or none: they are made in a hidden
    temporary folder inside ``folder`` and moved beside the folder's other files at the end.

    ``names``: the files the command will write (checked up front: existing ones are refused unless
    ``overwrite``). Used by commands whose ``--out`` may name one file of a set (``synth video CLIP.mp4``).
    """

    def __init__(
        self,
        folder: str | os.PathLike,
        names: Sequence[str],
        *,
        overwrite: bool = False,
        option: str = "--out",
    ) -> None:
        f = Path(folder).expanduser()
        if f.exists() and not f.is_dir():
            raise OutputError(
                f"{option} {f}: is an existing file; {option} must be a folder or a new file name"
            )
        for parent in f.parents:
            if parent.exists() and not parent.is_dir():
                raise OutputError(f"{option} {f}: {parent} is a file, not a folder")
        for name in names:
            if (f / name).exists() and not overwrite:
                raise OutputError(f"{option}: {f / name} exists; pass --overwrite to replace it")
        self.folder = f
        self._created: list[Path] = []
        self.path: Path | None = None

    def __enter__(self) -> StagedDir:
        for q in [*reversed(self.folder.parents), self.folder]:
            if not q.exists():
                q.mkdir()
                self._created.append(q)
        self.path = Path(tempfile.mkdtemp(prefix=".tmp-", dir=self.folder))
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        assert self.path is not None
        try:
            if exc_type is None:
                _move_contents(self.path, self.folder)
        finally:
            shutil.rmtree(self.path, ignore_errors=True)
            if exc_type is not None:
                _remove_created(self._created)
        return False

    def final(self, p: str | os.PathLike) -> Path:
        """Where a file written in the temporary folder ends up."""
        return self.folder / Path(p).name
