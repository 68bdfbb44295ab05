"""Pretrained models: a learner's ``state_dict`` with its name, config and metadata, in one file.

Written by ``sparc retrain``, read by ``sparc simulate --pretrained`` and by sessions whose
``SessionSpec.pretrained`` is set. The file is ``torch.save`` of plain containers and tensors,
read back with ``weights_only=True`` so that loading a model file cannot run code.
"""

from __future__ import annotations

import io
import json
import os
import re
import stat
import zipfile
from dataclasses import asdict, is_dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

from app.domain import InvalidSpec, LearnerName
from app.store import StoreError

if TYPE_CHECKING:
    from app.learner import Learner

FORMAT = "sparc-model/1"
#: The largest model file read by default (a trained model of ours is a few hundred KB).
MAX_MODEL_BYTES = 16 * 1024 * 1024
#: A model's name in the models folder: a plain file name, no path.
MODEL_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}")


def _learner_config(learner: Learner) -> dict[str, Any]:
    config = getattr(learner, "config", None)
    if config is None:
        return {}
    return asdict(config) if is_dataclass(config) and not isinstance(config, type) else dict(config)


def dumps(obj: Any) -> bytes:
    """``torch.save`` to bytes."""
    import torch

    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getvalue()


def loads(data: bytes, *, what: str = "data") -> Any:
    """``torch.load`` from bytes, safely (``weights_only``); StoreError if unreadable."""
    import torch

    try:
        return torch.load(io.BytesIO(data), weights_only=True, map_location="cpu")
    except Exception as err:  # torch raises many kinds (pickle, zip, runtime)
        raise StoreError(f"cannot read {what}: {err}".splitlines()[0]) from err


def save_model(learner: Learner, path: str | Path, *, metadata: dict[str, Any] | None = None) -> Path:
    """Save ``learner`` (its ``state_dict``, name and config) to ``path``; returns the path."""
    path = Path(path)
    payload = {
        "format": FORMAT,
        "name": str(learner.name),
        "config": _learner_config(learner),
        "state_dict": learner.state_dict(),
        # Plain JSON values only (a name given as an enum would not load with weights_only).
        "metadata": json.loads(json.dumps({"saved_at": datetime.now(UTC).isoformat(), **(metadata or {})})),
    }
    data = dumps(payload)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_bytes(data)
        tmp.replace(path)  # atomic: a crash never leaves half a model under the real name
    except OSError as err:
        raise StoreError(f"cannot write the model to {str(path)!r}: {err.strerror or err}") from err
    return path


def read_model_file(path: str | Path, *, max_bytes: int = MAX_MODEL_BYTES, follow: bool = True) -> bytes:
    """A model file's bytes: a regular file of at most ``max_bytes`` only (never a device or a FIFO).

    Opened without blocking (a FIFO would otherwise wait for a writer forever) and checked with
    ``fstat`` on the open file, so what is checked is what is read; ``follow=False`` refuses links.
    """
    flags = os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0)
    if not follow:
        flags |= getattr(os, "O_NOFOLLOW", 0)
    try:
        fd = os.open(path, flags)
    except OSError as err:
        raise StoreError(f"cannot read the model {str(path)!r}: {err.strerror or err}") from err
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise StoreError(
                f"{str(path)!r} is not a regular file: a model is a file written by sparc retrain"
            )
        if info.st_size > max_bytes:
            raise StoreError(f"the model {str(path)!r} is larger than {max_bytes} bytes")
        with os.fdopen(os.dup(fd), "rb") as f:
            data = f.read(max_bytes + 1)
    finally:
        os.close(fd)
    if len(data) > max_bytes:
        raise StoreError(f"the model {str(path)!r} is larger than {max_bytes} bytes")
    return data


def inflated_bytes(data: bytes) -> int:
    """What a model file's bytes take once read: ``torch.save`` writes a zip archive, whose members
    may be compressed (a 1 MB file of deflated zeros held a 1 GiB tensor), so the sum of its
    members' sizes as the archive declares them (the reader refuses a member that inflates to more
    than it declares); for anything else, its own length."""
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            return sum(member.file_size for member in archive.infolist())
    except (zipfile.BadZipFile, ValueError, OSError):
        return len(data)


def parse_model(
    data: bytes, *, what: str, max_bytes: int = MAX_MODEL_BYTES
) -> tuple[str, dict[str, Any], dict[str, Any], dict[str, Any]]:
    """``(name, config, state_dict, metadata)`` of a model file's bytes (read with ``weights_only``).

    The cap ``max_bytes`` holds for what the file inflates to (:func:`inflated_bytes`), checked
    before any tensor is made."""
    inflated = inflated_bytes(data)
    if inflated > max_bytes:
        raise StoreError(f"{what} inflates to {inflated} bytes, more than the {max_bytes} a model may take")
    payload = loads(data, what=f"{what} (not a SPARC Studio model file?)")
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise StoreError(f"{what} is not a SPARC Studio model file (expected format {FORMAT})")
    if payload.get("name") not in LearnerName.values() or not isinstance(payload.get("state_dict"), dict):
        raise StoreError(f"{what} names no known learner or has no weights")
    return (
        str(payload["name"]),
        dict(payload.get("config") or {}),
        payload["state_dict"],
        dict(payload.get("metadata") or {}),
    )


def load_model(
    path: str | Path, *, max_bytes: int = MAX_MODEL_BYTES
) -> tuple[str, dict[str, Any], dict[str, Any], dict[str, Any]]:
    """``(name, config, state_dict, metadata)`` of a model saved by :func:`save_model`."""
    data = read_model_file(path, max_bytes=max_bytes)
    return parse_model(data, what=f"the model {str(path)!r}", max_bytes=max_bytes)


class ModelShelf:
    """The models folder (``SPARC_MODELS_DIR``): sessions started from the web choose a model by name.

    A name is a plain file name in the folder (no path, no link, regular files only); an unknown,
    unreadable or odd one gets the same answer, so the API tells nothing about other files.
    """

    def __init__(self, folder: str | Path, *, max_bytes: int = MAX_MODEL_BYTES) -> None:
        self.folder = Path(folder)
        self.max_bytes = max_bytes

    def names(self) -> list[str]:
        """The models one may choose, by name: regular files within the size cap."""
        try:
            entries = list(os.scandir(self.folder))
        except OSError:
            return []
        return sorted(
            e.name
            for e in entries
            if MODEL_NAME.fullmatch(e.name)
            and e.is_file(follow_symlinks=False)
            and e.stat(follow_symlinks=False).st_size <= self.max_bytes
        )

    def _unknown(self, name: str) -> InvalidSpec:
        known = ", ".join(self.names()) or "none"
        return InvalidSpec(f"no model named {name!r} in the models folder (the models are: {known})")

    def read(self, name: str) -> bytes:
        """The named model's bytes; :class:`~app.domain.InvalidSpec` for anything but a model here."""
        if not MODEL_NAME.fullmatch(name):
            raise InvalidSpec(f"a model is chosen by its name (letters, digits, '.', '_', '-'), got {name!r}")
        try:
            return read_model_file(self.folder / name, max_bytes=self.max_bytes, follow=False)
        except StoreError:
            raise self._unknown(name) from None

    def load(self, name: str) -> tuple[str, dict[str, Any], dict[str, Any], dict[str, Any]]:
        """The named model, parsed."""
        return parse_model(self.read(name), what=f"the model {name!r}", max_bytes=self.max_bytes)

    def save(self, name: str, data: bytes) -> str:
        """Keep an uploaded model under ``name`` once it parses as one of ours (never overwrites)."""
        if not MODEL_NAME.fullmatch(name):
            raise InvalidSpec(f"a model's name is letters, digits, '.', '_', '-' (no path), got {name!r}")
        if len(data) > self.max_bytes:
            raise InvalidSpec(f"the model is larger than {self.max_bytes} bytes")
        try:
            parse_model(data, what="the uploaded file", max_bytes=self.max_bytes)
        except StoreError as exc:
            raise InvalidSpec(str(exc)) from None
        target = self.folder / name
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            tmp = self.folder / f".{name}.upload"
            tmp.write_bytes(data)
            try:
                os.link(tmp, target)  # fails if the name exists: an upload never replaces a model
            finally:
                tmp.unlink()
        except FileExistsError:
            raise InvalidSpec(f"a model named {name!r} exists already; choose another name") from None
        except OSError as err:
            raise StoreError(f"cannot write the model {name!r}: {err.strerror or err}") from err
        return name
