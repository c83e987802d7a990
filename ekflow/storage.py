"""Writing results so that a reader never sees half a file, and checking them afterwards.

Every file ekflow writes goes through :func:`write_atomically`: written to a temporary file
beside its place, flushed to the disk (``fsync``), renamed into place, and the folder's entry
flushed too, so that after a crash or a power cut a path holds either its old content or the
whole new one. Inside :func:`folder_syncs_together` (a campaign task of several tiny runs) the
folders are flushed once, when it ends, for all the files renamed there; each file's own
content is still flushed before its rename. :func:`file_checksum` is the sha256 a campaign
records for each run file.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import sys
import tempfile
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterator

from ekflow import netcdf_direct

if TYPE_CHECKING:
    import xarray as xr

CHECKSUM_CHUNK = 1 << 20
_WRITE_LOCK = threading.Lock()
_DEFERRED = threading.local()  # .folders: the folders to flush when folder_syncs_together ends


def write_atomically(path: Path | str, write: Callable[[Path], None]) -> Path:
    """Have ``write`` fill a temporary file beside ``path``, then put it in place whole.

    Parameters
    ----------
    path
        The file's final place; its folder is created if needed.
    write
        Called with the temporary file's path; it writes the complete content there.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OSError
        The file could not be written (the disk is full, the folder is read-only, ...);
        the temporary file is removed and ``path`` keeps what it held before.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(handle)
    temporary = Path(name)
    # mkstemp makes the file private; results are shared like any file the user writes
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.chmod(temporary, 0o666 & ~umask)
        write(temporary)
        _fsync(temporary, os.O_RDONLY)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    folders = getattr(_DEFERRED, "folders", None)
    if folders is None:
        _fsync_folder(path.parent)
    else:
        folders.add(path.parent)
    return path


@contextlib.contextmanager
def folder_syncs_together() -> Iterator[None]:
    """Flush the folders of the files :func:`write_atomically` renames on this thread once, on exit.

    One ``fsync`` of a folder makes every rename done in it so far durable: a task of several
    runs pays it once instead of once per run file. On exit, however it is left, every folder
    is flushed before control returns (so before the campaign records any of the files).
    """
    if getattr(_DEFERRED, "folders", None) is not None:  # nested: the outer one flushes
        yield
        return
    _DEFERRED.folders = set()
    try:
        yield
    finally:
        folders, _DEFERRED.folders = _DEFERRED.folders, None
        for folder in sorted(folders):
            _fsync_folder(folder)


def write_bytes_atomically(path: Path | str, data: bytes) -> Path:
    """Write ``data`` to ``path`` with :func:`write_atomically`."""
    return write_atomically(path, lambda temporary: temporary.write_bytes(data))


def write_netcdf_atomically(dataset: xr.Dataset, path: Path | str) -> Path:
    """Write ``dataset`` as netCDF-4 to ``path`` with :func:`write_atomically`.

    In-memory datasets of numbers and text (run files) go through :func:`ekflow.netcdf_direct.write_netcdf4`,
    any other through :meth:`xarray.Dataset.to_netcdf`; the file is the same.

    Raises
    ------
    OSError
        As :func:`write_atomically`; the netCDF library's own ``RuntimeError`` ("NetCDF: HDF
        error", which is what a full disk gives) becomes an ``OSError`` naming the file, with
        ``ENOSPC`` when the disk has no space left.
    """
    path = Path(path)
    encoding = coordinates_without_fill(dataset)

    def write(temporary: Path) -> None:
        try:
            with _local_locks():
                if netcdf_direct.writes_directly(dataset, encoding):  # a run file: the same file, in two thirds of the time
                    netcdf_direct.write_netcdf4(dataset, temporary, encoding)
                else:
                    dataset.to_netcdf(temporary, engine="netcdf4", encoding=encoding)
        except RuntimeError as error:
            raise _netcdf_error(error, temporary, path) from None

    return write_atomically(path, write)


def coordinates_without_fill(dataset: xr.Dataset) -> dict[str, dict[str, None]]:
    """The encoding that writes ``dataset``'s coordinates without a ``_FillValue``.

    CF 2.5.1: a coordinate has no missing values, and xarray gives every float a NaN fill
    unless told otherwise; a coordinate whose own encoding names a fill, or of text, keeps it.
    """
    return {
        str(name): {"_FillValue": None}
        for name, variable in dataset.coords.items()
        if "_FillValue" not in variable.encoding and variable.dtype.kind != "O"
    }


@contextlib.contextmanager
def _local_locks() -> Iterator[None]:
    """xarray's locks for one process's writes, also where a dask client is current.

    There xarray takes each file's lock from the dask scheduler (``distributed.Lock``): a
    round trip to it for each of a write's several hundred lock calls, 0.3 s a run file on a
    worker. The file is this process's alone (a temporary name, renamed when complete), and
    netCDF writes in one process are serialized anyway (HDF5's global lock): writes here take
    a lock of this module instead, with dask's scheduler setting, which is global, set to the
    local one meanwhile.
    """
    if "distributed" not in sys.modules:
        yield
        return
    import dask

    with _WRITE_LOCK, dask.config.set(scheduler="synchronous"):
        yield


def file_checksum(path: Path | str) -> tuple[str, int]:
    """The sha256 (hex) and size in bytes of a file, read in 1 MiB chunks."""
    digest = hashlib.sha256()
    size = 0
    with open(path, "rb") as stream:
        while chunk := stream.read(CHECKSUM_CHUNK):
            digest.update(chunk)
            size += len(chunk)
    return digest.hexdigest(), size


def _netcdf_error(error: RuntimeError, temporary: Path, path: Path) -> OSError:
    try:
        full = os.statvfs(temporary.parent).f_bavail == 0
    except OSError:
        full = False
    if full:
        return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
    return OSError(errno.EIO, f"the netCDF library could not write it ({' '.join(str(error).split())})", str(path))


def _fsync(path: Path, flags: int) -> None:
    descriptor = os.open(path, flags)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def _fsync_folder(folder: Path) -> None:
    """Flush the rename itself; some file systems cannot fsync a folder, which is harmless."""
    try:
        _fsync(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        pass
