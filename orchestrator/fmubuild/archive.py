"""The deterministic FMU archive: a zip whose bytes depend on nothing but its entries."""
from __future__ import annotations

import contextlib
import io
import os
import tempfile
import uuid
import zipfile
from pathlib import Path

from .sources import sources_hash

__all__ = ["ZIP_TIMESTAMP", "GUID_NAMESPACE", "entries_hash", "content_guid", "zip_bytes", "write_atomically"]

#: The timestamp of every zip entry (the earliest a zip can hold).
ZIP_TIMESTAMP = (1980, 1, 1, 0, 0, 0)
#: The namespace of the content-derived GUIDs / instantiation tokens.
GUID_NAMESPACE = uuid.uuid5(uuid.NAMESPACE_URL, "quadrotor-fmi/fmu")


def entries_hash(entries: dict[str, bytes]) -> str:
    """The content hash of archive entries.

    Parameters
    ----------
    entries : dict of str to bytes
        Archive member name -> content.

    Returns
    -------
    str
        SHA-256 hex digest of the entries sorted by name.
    """
    return sources_hash(sorted(entries.items()))


def content_guid(entries: dict[str, bytes]) -> str:
    """The GUID (FMI 2.0) or instantiation token (FMI 3.0) of an FMU with these entries.

    Parameters
    ----------
    entries : dict of str to bytes
        The FMU's members, with the token still empty in modelDescription.xml.

    Returns
    -------
    str
        ``{uuid}``, a name-based UUID of :func:`entries_hash`: the same content gives the same token.
    """
    return "{%s}" % uuid.uuid5(GUID_NAMESPACE, entries_hash(entries))


def zip_bytes(entries: dict[str, bytes]) -> bytes:
    """A zip of ``entries`` that depends on nothing but their names and contents.

    Sorted members, fixed timestamps (:data:`ZIP_TIMESTAMP`), Unix attributes 0644 and
    deflate level 9, whatever the building platform.

    Parameters
    ----------
    entries : dict of str to bytes
        Archive member name -> content.

    Returns
    -------
    bytes
        The zip file.
    """
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=ZIP_TIMESTAMP)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # Unix, whatever the building platform
            info.external_attr = 0o644 << 16
            archive.writestr(info, entries[name], compresslevel=9)
    return buffer.getvalue()


def write_atomically(target: Path, data: bytes) -> None:
    """Write a file via a temporary file and a rename, so readers never see a partial file.

    Parameters
    ----------
    target : pathlib.Path
        The file to write; its folder must exist.
    data : bytes
        Its content; the file gets mode 0644.

    Raises
    ------
    OSError
        If the file cannot be written (the temporary file is removed).
    """
    handle, temporary = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    try:
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)
        os.chmod(temporary, 0o644)
        os.replace(temporary, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise
