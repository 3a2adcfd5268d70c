"""TIFF stacks: lazy reading in z-slabs, streamed atomic writing with voxel size.

Reading
-------
:func:`open_volume` accepts a multi-page TIFF, BigTIFF, ImageJ hyperstack,
OME-TIFF, or a folder / glob of per-slice TIFFs. Nothing is loaded on open:

* uncompressed contiguous image data (what ct2fibre, ImageJ and most CT
  reconstruction software write) is read with positional reads
  (``os.preadv``) straight into the slab buffer. We do not use
  ``numpy.memmap`` here: every page of a mapping that a slab touches counts
  towards the process's resident set until the kernel reclaims it, so
  streaming a stack through a mapping drives the RSS up to the file size (see
  ``benchmarks/bench_io.py``);
* compressed, tiled or scattered pages go through tifffile's zarr store
  (``series.aszarr()``), which decodes only the pages of the requested slices;
* folder stacks open only the files of the requested slices.

Voxel size comes from OME ``PhysicalSize*`` (with units), ImageJ calibration
(``unit``, ``spacing``, resolution), ct2fibre's own ``spacing`` metadata or
resolution tags in cm/inch; ``voxel_um=`` overrides. Without any of them the
open fails: never a silent default of 1.

Writing
-------
:func:`write_volume` writes BigTIFF page by page from an array, a
:class:`Volume` or an iterator of slabs, to a temporary file renamed into
place at the end. The voxel size goes into tifffile's shaped JSON metadata
(``spacing``, ``unit``) and into the resolution tags in pixels per cm, which
Fiji/ImageJ (Bio-Formats and ImageJ's own opener) show as μm.
"""

from __future__ import annotations

import contextlib
import glob as _glob
import logging
import os
import re
import struct
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np
import tifffile

from .._shared.atomic import atomic_path
from .._shared.errors import InputError, file_error
from .._shared.validation import check_positive
from ._metadata import VoxelInfo, voxel_from_tiff
from ._volume import SUPPORTED_DTYPES, Slab, Volume, _Backend, check_dtype, iter_slabs

__all__ = ["Volume", "Slab", "open_volume", "read_volume", "write_volume", "iter_slabs"]

logger = logging.getLogger(__name__)

_TIFF_SUFFIXES = (".tif", ".tiff")
_ANISO_RTOL = 1e-3


# --------------------------------------------------------------------------- helpers
class _TiffLog(logging.Handler):
    """Collect tifffile's log records while a file is parsed (it logs, not raises, on damage)."""

    def __init__(self):
        super().__init__(logging.WARNING)
        self.errors: list[str] = []
        self.warnings: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        msg = record.getMessage()
        (self.errors if record.levelno >= logging.ERROR else self.warnings).append(msg)


@contextlib.contextmanager
def _capture_tifffile_log() -> Iterator[_TiffLog]:
    log = logging.getLogger("tifffile")
    handler = _TiffLog()
    old = log.propagate
    log.addHandler(handler)
    log.propagate = False
    try:
        yield handler
    finally:
        log.removeHandler(handler)
        log.propagate = old


def _natural_key(p: Path):
    """Sort key putting ``slice_2`` before ``slice_10``."""
    return [(0, int(t), "") if t.isdigit() else (1, 0, t.lower()) for t in re.split(r"(\d+)", p.name)]


def _resolve_voxel(where, info: VoxelInfo, voxel_um) -> tuple[float, str]:
    """Pick the voxel size: the override, else the file's cubic voxel size."""
    if voxel_um is not None:
        vs = check_positive(voxel_um, "voxel size", "μm")
        known = [v for v in (info.x, info.y, info.z) if v is not None]
        if known and any(abs(v - vs) > _ANISO_RTOL * vs for v in known):
            logger.info("%s: voxel size %g μm given overrides %g μm in the file (%s)", where, vs, known[0], info.source)
        return vs, "given"
    if not info.found:
        raise file_error(
            where,
            "no voxel size in the file metadata (looked for OME PhysicalSize, ImageJ calibration, "
            "ct2fibre spacing and resolution tags in cm/inch); pass --voxel-size UM",
        )
    sizes = {ax: v for ax, v in (("x", info.x), ("y", info.y), ("z", info.z)) if v is not None}
    ref = sizes.get("z", sizes.get("x"))  # spacing is stored as a float, x/y as a rational
    if any(abs(v - ref) > _ANISO_RTOL * ref for v in sizes.values()):
        desc = ", ".join(f"{ax} = {v:.6g}" for ax, v in sizes.items())
        raise file_error(
            where,
            f"anisotropic voxels ({desc} μm, from {info.source}); ct2fibre needs cubic voxels: "
            "resample the stack, or pass --voxel-size UM to override",
        )
    source = info.source
    if "z" not in sizes:
        source += " (x/y; z spacing not stored, taken equal)"
    elif "x" not in sizes:
        source += " (z spacing; x/y taken equal)"
    return float(ref), source


# --------------------------------------------------------------------------- backends
class _RawTiffBackend(_Backend):
    """Contiguous uncompressed image data: one positional read per slab, no mapping."""

    def __init__(self, path: Path, offset: int, shape, file_dtype: np.dtype, describe: str):
        self.path = path
        self.offset = int(offset)
        self.shape = tuple(int(s) for s in shape)
        self._file_dtype = np.dtype(file_dtype)
        self.dtype = self._file_dtype.newbyteorder("=")
        self.describe = describe
        self._slice_bytes = self.shape[1] * self.shape[2] * self.dtype.itemsize
        need = self.offset + self.shape[0] * self._slice_bytes
        size = os.path.getsize(path)
        if need > size:
            raise file_error(
                path,
                f"truncated or corrupt TIFF: the image data needs {need} bytes, the file has {size}",
            )
        self._fd = os.open(path, os.O_RDONLY | getattr(os, "O_BINARY", 0))

    def read(self, z0: int, z1: int) -> np.ndarray:
        n = max(0, z1 - z0)
        out = np.empty((n,) + self.shape[1:], self._file_dtype)
        if n:
            if self._fd is None:
                raise InputError(f"{self.path}: the volume is closed")
            buf = memoryview(out.reshape(-1).view(np.uint8))
            off = self.offset + z0 * self._slice_bytes
            got = 0
            while got < len(buf):
                if hasattr(os, "preadv"):
                    k = os.preadv(self._fd, [buf[got:]], off + got)
                else:  # pragma: no cover - platforms without preadv
                    chunk = os.pread(self._fd, len(buf) - got, off + got)
                    k = len(chunk)
                    buf[got : got + k] = chunk
                if k == 0:
                    raise file_error(self.path, f"truncated or corrupt TIFF: slices {z0}..{z1 - 1} end past the end of the file")
                got += k
        if not self._file_dtype.isnative:
            out.byteswap(inplace=True)
            out = out.view(self.dtype)
        return out

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


class _ZarrTiffBackend(_Backend):
    """Any other TIFF layout: tifffile's zarr store decodes only the pages asked for."""

    def __init__(self, path: Path, series, describe: str):
        import zarr

        self.path = path
        self._store = series.aszarr()
        self._z = zarr.open(self._store, mode="r")
        self.shape = tuple(int(s) for s in self._z.shape)
        self.dtype = np.dtype(self._z.dtype).newbyteorder("=")
        self.describe = describe

    def read(self, z0: int, z1: int) -> np.ndarray:
        with _capture_tifffile_log() as log:
            try:
                out = np.asarray(self._z[z0:z1])
            except Exception as exc:
                raise file_error(
                    self.path,
                    f"corrupt or truncated image data in slices {z0}..{z1 - 1} ({type(exc).__name__}: {exc})",
                ) from None
        if log.errors:
            raise file_error(self.path, f"corrupt or truncated image data in slices {z0}..{z1 - 1} ({log.errors[0]})")
        return out.astype(self.dtype, copy=False)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._store.close()


class _FolderBackend(_Backend):
    """One 2-D TIFF per slice; a read opens only the files of the requested slices."""

    def __init__(self, where: str, files: list[Path], yx, dtype):
        self.where = where
        self.files = files
        self.shape = (len(files),) + tuple(int(s) for s in yx)
        self.dtype = np.dtype(dtype)
        self.describe = f"{len(files)} per-slice TIFF files"

    def read(self, z0: int, z1: int) -> np.ndarray:
        out = np.empty((max(0, z1 - z0),) + self.shape[1:], self.dtype)
        for k, z in enumerate(range(z0, z1)):
            f = self.files[z]
            with _open_tiff(f) as (tif, _log):
                pages = tif.pages
                if len(pages) != 1:
                    raise file_error(f, f"has {len(pages)} pages; a folder stack needs one 2-D image per file")
                page = pages.first
                if page.samplesperpixel > 1:
                    raise file_error(f, f"RGB/multi-sample pixels ({page.samplesperpixel} samples); a stack needs greyscale slices")
                if tuple(page.shape) != self.shape[1:]:
                    raise file_error(
                        f,
                        f"slice shape {tuple(page.shape)} differs from {self.shape[1:]} of {self.files[0].name}; "
                        "all slices of a stack must have the same shape",
                    )
                if np.dtype(page.dtype) != self.dtype:
                    raise file_error(f, f"pixel type {np.dtype(page.dtype).name} differs from {self.dtype.name} of {self.files[0].name}")
                try:
                    out[k] = page.asarray()
                except Exception as exc:
                    raise file_error(f, f"truncated or corrupt TIFF ({type(exc).__name__}: {exc})") from None
        return out


# --------------------------------------------------------------------------- opening
@contextlib.contextmanager
def _open_tiff(path: Path):
    """Open ``path`` with tifffile, turning every failure into a one-line InputError."""
    if not path.exists():
        raise file_error(path, "file not found")
    if path.is_dir():
        raise file_error(path, "is a folder, expected a TIFF file")
    with _capture_tifffile_log() as log:
        try:
            tif = tifffile.TiffFile(path)
        except tifffile.TiffFileError as exc:
            msg = str(exc)
            if "not a TIFF" in msg:
                raise file_error(path, "not a TIFF file") from None
            raise file_error(path, f"truncated or corrupt TIFF ({msg})") from None
        except (OSError, ValueError, EOFError, IndexError, KeyError, TypeError, struct.error) as exc:
            raise file_error(path, f"not a readable TIFF file ({type(exc).__name__}: {exc})") from None
    try:
        yield tif, log
    finally:
        tif.close()


def _tiff_source(path: Path):
    """Open one TIFF file lazily; returns (backend, VoxelInfo, closer)."""
    stack = contextlib.ExitStack()
    tif, log = stack.enter_context(_open_tiff(path))
    try:
        with _capture_tifffile_log() as log2:
            try:
                series_list = tif.series
                series = series_list[0] if series_list else None
                page = series.keyframe if series is not None else None
                contiguous = series is not None and series.dataoffset is not None and page.compression == 1 and not page.is_tiled
                # counting pages parses every IFD: only when the layout needs it
                npages = len(tif.pages) if series is not None and (not contiguous or series.kind in ("generic", "uniform")) else None
            except Exception as exc:
                raise file_error(path, f"truncated or corrupt TIFF ({type(exc).__name__}: {exc})") from None
        damage = log.errors + log2.errors + [w for w in log.warnings + log2.warnings if "corrupt" in w or "truncat" in w]
        if damage:
            raise file_error(path, f"truncated or corrupt TIFF ({damage[0]})")
        if series is None or page is None:
            raise file_error(path, "no images in the file")
        if page.samplesperpixel > 1 or "S" in series.axes:
            raise file_error(
                path,
                f"RGB/multi-sample pages ({page.samplesperpixel} samples per pixel); "
                "a CT stack needs greyscale pages (convert to 8/16-bit greyscale first)",
            )
        if len(series_list) > 1:
            shapes = sorted({tuple(s.shape[-2:]) for s in series_list})
            if len(shapes) > 1:
                raise file_error(
                    path,
                    f"pages of different shapes ({', '.join('x'.join(map(str, s)) for s in shapes[:4])}); "
                    "a stack needs pages of one shape",
                )
            raise file_error(path, f"contains {len(series_list)} separate image series; expected one (Z, Y, X) stack")
        shape = tuple(int(s) for s in series.shape)
        if len(shape) == 2:
            raise file_error(path, f"a single 2-D image ({shape[0]}x{shape[1]}); a (Z, Y, X) stack is needed")
        if len(shape) != 3:
            raise file_error(
                path,
                f"has {len(shape)}-D data (axes {series.axes}, shape {shape}); a (Z, Y, X) stack with one "
                "channel and one time point is needed (split channels/frames first)",
            )
        if npages is not None and series.kind in ("generic", "uniform") and shape[0] < npages:
            raise file_error(path, f"pages of different shapes (only {shape[0]} of {npages} pages match the first)")
        check_dtype(series.dtype, str(path))
        # The data of the last page must lie inside the file (catches cut-off compressed files).
        size = os.path.getsize(path)
        last = tif.pages[npages - 1] if npages else None  # contiguous data is checked by its backend
        if last is not None and getattr(last, "dataoffsets", None):
            end = max(o + c for o, c in zip(last.dataoffsets, last.databytecounts))
            if end > size:
                raise file_error(path, f"truncated or corrupt TIFF: the last page's data ends at byte {end}, the file has {size}")
        info = voxel_from_tiff(tif)
        kind = {"ome": "OME-TIFF", "imagej": "ImageJ TIFF", "shaped": "TIFF"}.get(series.kind, "multi-page TIFF")
        big = "BigTIFF" if tif.is_bigtiff else "classic TIFF"
        if not hasattr(page.compression, "name"):  # a code tifffile does not know (damaged tag)
            raise file_error(path, f"unknown TIFF compression code {page.compression!r} (corrupt file?)")
        comp = page.compression.name.lower() if page.compression != 1 else "uncompressed"
        if contiguous:
            file_dtype = np.dtype(series.dtype).newbyteorder(tif.byteorder)
            backend = _RawTiffBackend(path, series.dataoffset, shape, file_dtype, f"{kind}, {big}, {comp}, contiguous")
        else:
            backend = _ZarrTiffBackend(path, series, f"{kind}, {big}, {comp}, read via zarr")
        stack.callback(backend.close)
    except BaseException:
        stack.close()
        raise
    return backend, info, stack.close


def _folder_files(path: Path) -> list[Path]:
    files = [
        p
        for p in path.iterdir()
        if p.is_file() and p.suffix.lower() in _TIFF_SUFFIXES and not p.name.startswith(".")
    ]
    if not files:
        raise file_error(path, "empty folder: no .tif/.tiff files to stack")
    return sorted(files, key=_natural_key)


def _folder_source(where: str, files: list[Path]):
    """Per-slice stack: check the first and last file now, the others when read."""
    first = files[0]
    with _open_tiff(first) as (tif, log):
        if log.errors:
            raise file_error(first, f"truncated or corrupt TIFF ({log.errors[0]})")
        if len(tif.pages) != 1:
            raise file_error(
                first,
                f"has {len(tif.pages)} pages; a folder stack needs one 2-D image per file "
                "(open a multi-page file directly)",
            )
        page = tif.pages.first
        if page.samplesperpixel > 1:
            raise file_error(first, f"RGB/multi-sample pixels ({page.samplesperpixel} samples); a stack needs greyscale slices")
        yx = tuple(page.shape)
        if len(yx) != 2:
            raise file_error(first, f"expected a 2-D slice, got shape {yx}")
        dtype = check_dtype(page.dtype, str(first))
        info = voxel_from_tiff(tif)
    backend = _FolderBackend(where, files, yx, dtype)
    if len(files) > 1:
        backend.read(len(files) - 1, len(files))  # shape/dtype check of the last file
    return backend, info


def _open_source(path) -> tuple[_Backend, VoxelInfo, str, int, object]:
    """Open a file, folder or glob lazily: (backend, voxel info, where, disk bytes, closer)."""
    p = Path(path)
    s = os.fspath(path)
    if p.is_dir():
        files = _folder_files(p)
        backend, info = _folder_source(str(p), files)
        return backend, info, str(p), sum(f.stat().st_size for f in files), None
    if not p.exists() and _glob.has_magic(s):
        files = sorted((Path(f) for f in _glob.glob(s) if Path(f).is_file()), key=_natural_key)
        if not files:
            raise file_error(s, "no files match this pattern")
        backend, info = _folder_source(s, files)
        return backend, info, s, sum(f.stat().st_size for f in files), None
    backend, info, closer = _tiff_source(p)
    return backend, info, str(p), os.path.getsize(p), closer


def open_volume(path: str | os.PathLike, *, voxel_um: float | None = None) -> Volume:
    """Open a TIFF stack lazily (nothing is loaded until sliced or iterated).

    Parameters
    ----------
    path : str or PathLike
        A multi-page TIFF / BigTIFF / ImageJ / OME-TIFF file, a folder of
        per-slice TIFFs, or a glob such as ``"scan/slice_*.tif"`` (slices in
        natural order: ``slice_2`` before ``slice_10``). Pixel types: uint8,
        int8, uint16, int16, float32.
    voxel_um : float, optional
        Voxel size in μm; overrides the file's metadata. Without it and
        without metadata an :class:`InputError` is raised (never a silent 1).

    Returns
    -------
    Volume
        Use as a context manager (or call ``close()``) to release the file.

    Raises
    ------
    InputError
        Missing file, not a TIFF, truncated/corrupt, RGB pages, pages of
        different shapes, a single 2-D image, an empty folder, an unsupported
        pixel type, no or anisotropic voxel size. The message names the file.
    """
    backend, info, where, disk, closer = _open_source(path)
    try:
        vs, source = _resolve_voxel(where, info, voxel_um)
        return Volume(
            where, backend, vs, closer=closer, voxel_source=source, format=backend.describe, disk_bytes=disk
        )
    except BaseException:
        backend.close()
        if closer is not None:
            closer()
        raise


def _reopen(path: str, voxel_um: float, voxel_source: str) -> Volume:
    vol = open_volume(path, voxel_um=voxel_um)
    vol.voxel_source = voxel_source
    return vol


def read_volume(path: str | os.PathLike, *, voxel_um: float | None = None) -> tuple[np.ndarray, float]:
    """Read a whole TIFF stack into memory.

    Returns
    -------
    array : (Z, Y, X) ndarray
    voxel_um : float
        Voxel size in μm (see :func:`open_volume`).
    """
    with open_volume(path, voxel_um=voxel_um) as vol:
        return vol.read(), vol.voxel_um


# --------------------------------------------------------------------------- writing
def write_volume(
    path: str | os.PathLike,
    data,
    *,
    voxel_um: float,
    shape: tuple[int, int, int] | None = None,
    dtype=None,
    compression: str | None = None,
    slab: int = 64,
) -> Path:
    """Write a (Z, Y, X) stack as BigTIFF with its voxel size, slab by slab, atomically.

    Parameters
    ----------
    path : str or PathLike
        Output file (``.tif``). Written to a temporary file beside it and
        renamed at the end: a failure never leaves a partial file.
    data : (Z, Y, X) array-like, Volume, or iterable of ndarray / Slab
        The whole stack (ndarray, or any array-like with ``shape``/``dtype``
        such as a memmap, zarr or dask array); a :class:`Volume`; both are
        written in slabs of ``slab`` slices; or an iterable of z-slabs (each (z, Y, X) or (Y, X); for a
        :class:`Slab` its ``core``) written in order without holding the
        stack in memory, for which ``shape`` and ``dtype`` are required.
    voxel_um : float
        Voxel size in μm: stored as ``spacing``/``unit`` metadata (read back
        by :func:`open_volume`) and as resolution tags in pixels per cm (shown
        as μm by Fiji/ImageJ).
    shape : (Z, Y, X) tuple of int, optional
        Required with an iterator.
    dtype : numpy dtype, optional
        Required with an iterator; one of uint8, int8, uint16, int16, float32
        (bool is stored as uint8 0/1).
    compression : str, optional
        A tifffile compression (e.g. ``"zlib"``, ``"zstd"``); default none,
        which keeps the file readable without decoding and fastest to stream.
    slab : int
        Slices per read when ``data`` is an array-like or a :class:`Volume`.

    Returns
    -------
    Path
        ``path``.
    """
    path = Path(path)
    vs = check_positive(voxel_um, "voxel_um", "μm")
    if isinstance(data, Volume):
        shape, src_dtype = data.shape, data.dtype
        blocks: Iterable = (s.data for s in data.iter_slabs(slab=slab))
    elif hasattr(data, "shape") and hasattr(data, "dtype") and hasattr(data, "__getitem__"):
        # ndarray, memmap, zarr or dask array: written slab by slab
        if len(data.shape) != 3:
            raise InputError(f"volume must be 3-D (Z, Y, X), got shape {tuple(data.shape)}")
        shape, src_dtype = tuple(data.shape), data.dtype
        blocks = (np.asarray(data[k : k + slab]) for k in range(0, shape[0], slab))
    else:
        if shape is None or dtype is None:
            raise InputError("writing slabs from an iterator needs shape= (Z, Y, X) and dtype=")
        shape = tuple(int(s) for s in shape)
        if len(shape) != 3 or min(shape) < 1:
            raise InputError(f"shape must be (Z, Y, X) with positive sizes, got {shape}")
        src_dtype = np.dtype(dtype)
        blocks = data
    want = np.dtype(dtype) if dtype is not None else np.dtype(src_dtype)
    out_dtype = np.dtype(np.uint8) if want == bool else check_dtype(want, str(path))
    shape = tuple(int(s) for s in shape)
    if shape[0] == 0:
        raise InputError(f"{path}: cannot write an empty stack (shape {shape})")

    def _pages():
        n = 0
        for block in blocks:
            if isinstance(block, Slab):
                block = block.core
            block = np.asarray(block)
            if block.ndim == 2:
                block = block[None]
            if block.ndim != 3 or block.shape[1:] != shape[1:]:
                raise InputError(f"{path}: slab of shape {block.shape} does not fit slices of shape {shape[1:]}")
            block = block.astype(out_dtype, copy=False)
            for k in range(block.shape[0]):
                n += 1
                if n > shape[0]:
                    raise InputError(f"{path}: the slabs hold more than the {shape[0]} slices shape= says")
                yield block[k]
        if n != shape[0]:
            raise InputError(f"{path}: the slabs held {n} slices, shape= says {shape[0]}")

    pages = _pages()
    px_per_cm = 1e4 / vs
    with atomic_path(path) as tmp:
        tifffile.imwrite(
            tmp,
            pages,
            shape=shape,
            dtype=out_dtype,
            bigtiff=True,
            photometric="minisblack",
            compression=compression,
            resolution=(px_per_cm, px_per_cm),
            resolutionunit="CENTIMETER",
            metadata={"axes": "ZYX", "spacing": vs, "unit": "um"},
        )
        for _ in pages:  # the iterator must be exhausted exactly: more slices is an error
            pass
    logger.info("wrote %s: %s %s, voxel %g μm", path, shape, out_dtype.name, vs)
    return path



