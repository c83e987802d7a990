"""A user's labelled electrode image: reading it, checking it, and finding its flow paths.

An image is an integer array of labels, one a voxel, with axes (y, x) in 2D and (z, y, x) in
3D:

- ``0``: pore, filled with electrolyte;
- ``1``: carbon;
- ``2``: Li₂O₂ deposit;
- any other positive value: solid, treated as carbon.

A boolean array is read as solid (``True``, carbon) and pore (``False``). :func:`load_image`
reads ``.npy``, TIFF (``.tif``, ``.tiff``: one page is a 2D image, a stack of pages a 3D one)
and netCDF (``.nc``) files and refuses, with a one-line :class:`ImageError` that starts with
``image: ``, whatever is not such an image: float, negative or out-of-shape labels, images
without pore space, images over :data:`MAX_VOXELS` voxels (checked from the file's header,
before its data are read) and files it cannot read.

The pore space's connected components (face neighbours: 4 in 2D, 6 in 3D) are joined across
the periodic sides of the image by :func:`pore_components`; :func:`percolating_components`
tells which of them carry flow along an axis, and :func:`check_percolation` refuses an image
where none does. Across a periodic axis a component percolates when it connects to its own
periodic copy (it is infinite in the tiled medium), which is more than touching both faces:
each non-periodic cluster is a node of a union-find, each pore-to-pore contact across a
periodic face an edge that shifts the image copy by one period, and a component percolates
along an axis when one of its cycles has a non-zero net shift along that axis.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ekflow.scenes.parameters import ParameterError

PORE, CARBON, DEPOSIT = 0, 1, 2
SUFFIXES = (".npy", ".tif", ".tiff", ".nc")
MAX_VOXELS = 50_000_000
# The array axes of each letter, by the image's dimension.
AXES = {2: ("y", "x"), 3: ("z", "y", "x")}
# netCDF: the variable read when a file has several data variables.
LABELS_VARIABLE = "labels"
_CAUSE_CHARACTERS = 160


class ImageError(ParameterError):
    """An image file or array that is not a labelled electrode image.

    The message is one line that starts with ``image: ``, says what is wrong and what is
    allowed.
    """

    def __init__(self, problem: str) -> None:
        super().__init__(_one_line(f"image: {problem}"))


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _cause(exc: BaseException) -> str:
    text = _one_line(exc) or type(exc).__name__
    if len(text) > _CAUSE_CHARACTERS:
        text = text[: _CAUSE_CHARACTERS - 3] + "..."
    return text


def axis_index(letter: str, dim: int) -> int:
    """The array axis of the axis letter ``letter`` in an image of dimension ``dim``.

    Parameters
    ----------
    letter
        ``"x"`` or ``"y"`` in 2D (array axes (y, x)); ``"x"``, ``"y"`` or ``"z"`` in 3D
        (array axes (z, y, x)); case and surrounding spaces are ignored.
    dim
        2 or 3.

    Returns
    -------
    int
        The axis of the array: ``axis_index("x", 2) == 1``, ``axis_index("z", 3) == 0``.

    Raises
    ------
    ParameterError
        One line naming ``flow_axis`` and the letters the image's dimension has.
    """
    if dim not in AXES:
        raise ImageError(f"{dim}D image; allowed: 2D (y, x) or 3D (z, y, x)")
    letters = AXES[dim]
    word = letter.strip().lower() if isinstance(letter, str) else letter
    if word not in letters:
        shown = repr(_one_line(letter)) if isinstance(letter, str) else _one_line(repr(letter))
        allowed = ", ".join(sorted(letters))
        raise ParameterError(f"parameter 'flow_axis' = {shown} is not an axis of a {dim}D image; allowed: {allowed}")
    return letters.index(word)


# ----------------------------------------------------------------------------------------
# Reading


def load_image(path: str | Path) -> np.ndarray:
    """Read a labelled image from a ``.npy``, ``.tif``/``.tiff`` or ``.nc`` file and check it.

    Parameters
    ----------
    path
        The file. ``.npy``: a numpy array saved without pickle. ``.tif``/``.tiff``: one page
        (2D) or a stack of equally shaped pages (3D, the pages along z). ``.nc``: the file's
        one data variable, or the variable ``labels`` when it has several; a variable whose
        dimensions are named ``y, x`` or ``z, y, x`` in another order is transposed to that
        order.

    Returns
    -------
    numpy.ndarray
        A new integer array of labels in native byte order, axes (y, x) or (z, y, x); a
        boolean image becomes ``uint8`` (``True`` → 1, carbon).

    Raises
    ------
    ImageError
        One line starting with ``image: ``: the file is missing, has another suffix, cannot
        be read, or holds no allowed image (see :func:`check_labels`).
    """
    path = Path(path)
    if not path.is_file():
        what = "is not a file" if path.exists() else "does not exist"
        raise ImageError(f"file {str(path)!r} {what}; allowed: an existing {', '.join(SUFFIXES)} file")
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ImageError(f"file {path.name!r} has suffix {path.suffix or 'none'!r}; allowed: {', '.join(SUFFIXES)}")
    reader = {".npy": _read_npy, ".tif": _read_tiff, ".tiff": _read_tiff, ".nc": _read_netcdf}[suffix]
    try:
        labels = reader(path)
    except ImageError:
        raise
    except Exception as exc:  # a hostile or broken file may fail in any of the readers' ways
        kind = {".npy": "a numpy .npy file", ".nc": "netCDF"}.get(suffix, "TIFF")
        raise ImageError(f"cannot read {path.name!r} as {kind}: {_cause(exc)}") from None
    return check_labels(labels)


def _check_header(shape: tuple[int, ...], dtype: np.dtype) -> None:
    """Refuse from the header alone what :func:`check_labels` would refuse after reading."""
    _check_dtype(np.dtype(dtype))
    _check_shape(tuple(int(n) for n in shape))


def _needs_pickle(path: Path) -> ImageError:
    return ImageError(
        f"{path.name!r} holds Python objects (it would need pickle); "
        "allowed: integer or boolean labels saved with numpy.save"
    )


def _read_npy(path: Path) -> np.ndarray:
    from numpy.lib import format as npy

    with open(path, "rb") as file:
        try:
            version = npy.read_magic(file)
        except ValueError:
            raise ImageError(
                f"{path.name!r} is not a numpy .npy file; allowed: one array saved with numpy.save"
            ) from None
        # The header (shape, dtype) is checked before any data are read: a hostile header may
        # announce more voxels than the file, or this machine, holds.
        if version == (1, 0):
            shape, _, dtype = npy.read_array_header_1_0(file)
        elif version == (2, 0):
            shape, _, dtype = npy.read_array_header_2_0(file)
        else:  # numpy writes 3.0 only for structured types with non-Latin-1 field names
            raise ImageError(
                f"{path.name!r} has .npy format version {version[0]}.{version[1]}; "
                "allowed: versions 1.0 and 2.0, as numpy.save writes plain integer arrays"
            )
    if dtype.hasobject:
        raise _needs_pickle(path)
    _check_header(shape, dtype)
    try:
        return np.load(path, allow_pickle=False)
    except ValueError as exc:
        if "pickle" in str(exc):
            raise _needs_pickle(path) from None
        raise


def _read_tiff(path: Path) -> np.ndarray:
    import tifffile

    with tifffile.TiffFile(path) as tif:
        series = tif.series
        if not series:
            raise ImageError(f"{path.name!r} holds no image; allowed: a TIFF with one page or a stack of pages")
        first = series[0]
        if len(series) == 1:
            _check_header(first.shape, first.dtype)
            return np.asarray(first.asarray())
        # Pages written one by one come back as one series each: a stack of 2D pages.
        shapes = {tuple(s.shape) for s in series}
        dtypes = {np.dtype(s.dtype) for s in series}
        if len(shapes) != 1 or len(dtypes) != 1 or len(first.shape) != 2:
            raise ImageError(
                f"{path.name!r} holds {len(series)} images of shapes {sorted(shapes)}; "
                "allowed: one image, or a stack of 2D pages of one shape and type"
            )
        _check_header((len(series), *first.shape), first.dtype)
        return np.stack([np.asarray(s.asarray()) for s in series])


def _read_netcdf(path: Path) -> np.ndarray:
    import xarray as xr

    # mask_and_scale=False: a _FillValue must not turn integer labels into floats with NaN.
    with xr.open_dataset(path, mask_and_scale=False, decode_times=False) as dataset:
        names = [str(name) for name in dataset.data_vars]
        if not names:
            raise ImageError(
                f"{path.name!r} has no data variable; allowed: a file with one, or one named {LABELS_VARIABLE!r}"
            )
        if len(names) == 1:
            name = names[0]
        elif LABELS_VARIABLE in names:
            name = LABELS_VARIABLE
        else:
            shown = ", ".join(repr(n) for n in names[:8]) + (", ..." if len(names) > 8 else "")
            raise ImageError(
                f"{path.name!r} has data variables {shown}; "
                f"allowed: one data variable, or one named {LABELS_VARIABLE!r}"
            )
        variable = dataset[name]
        dims = tuple(str(d) for d in variable.dims)
        for letters in AXES.values():
            if dims != letters and sorted(dims) == sorted(letters):
                variable = variable.transpose(*letters)
        _check_header(variable.shape, variable.dtype)
        return np.asarray(variable.values)


# ----------------------------------------------------------------------------------------
# Checking


_ALLOWED_LABELS = "allowed: integer or boolean labels (0 pore, 1 carbon, 2 Li2O2, other > 0 solid)"


def _check_dtype(dtype: np.dtype) -> None:
    if dtype.kind in "iub":
        return
    if dtype.kind == "f":
        raise ImageError(f"labels are {dtype} (floating point); {_ALLOWED_LABELS}")
    raise ImageError(f"labels of type {dtype}; {_ALLOWED_LABELS}")


def _check_shape(shape: tuple[int, ...]) -> None:
    if len(shape) not in AXES:
        raise ImageError(f"{len(shape)}D array of shape {shape}; allowed: 2D (y, x) or 3D (z, y, x)")
    if min(shape) < 2:
        axes = AXES[len(shape)]
        short = ", ".join(f"{a} = {n}" for a, n in zip(axes, shape) if n < 2)
        raise ImageError(f"shape {shape} has {short} voxels; allowed: at least 2 voxels along every axis")
    voxels = int(np.prod(shape, dtype=np.int64))
    if voxels > MAX_VOXELS:
        raise ImageError(f"shape {shape} has {voxels:,} voxels; allowed: at most {MAX_VOXELS:,}")


def check_labels(labels: np.ndarray) -> np.ndarray:
    """Check an array of labels and return a new integer copy of it.

    Parameters
    ----------
    labels
        2D (y, x) or 3D (z, y, x) integer or boolean labels.

    Returns
    -------
    numpy.ndarray
        A copy in native byte order; booleans become ``uint8``.

    Raises
    ------
    ImageError
        Float or other non-integer labels, other than 2 or 3 axes, an axis of fewer than 2
        voxels, more than :data:`MAX_VOXELS` voxels, negative labels, or no pore voxel.
    """
    labels = np.asarray(labels)
    _check_dtype(labels.dtype)
    _check_shape(labels.shape)
    if labels.dtype.kind == "b":
        labels = labels.astype(np.uint8)
    else:
        labels = labels.astype(labels.dtype.newbyteorder("="), copy=True)
    if labels.dtype.kind == "i":
        lowest = int(labels.min())
        if lowest < 0:
            raise ImageError(f"negative label {lowest} ({int((labels < 0).sum()):,} voxels); allowed: labels >= 0")
    if not np.any(labels == PORE):
        raise ImageError("no pore voxel (label 0); allowed: an image with pore space")
    return labels


# ----------------------------------------------------------------------------------------
# Connectivity


def _check_mask(pore: np.ndarray, periodic: Sequence[bool]) -> tuple[np.ndarray, tuple[bool, ...]]:
    pore = np.asarray(pore)
    if pore.dtype != np.bool_:
        raise ValueError(f"pore must be a boolean mask (True = pore), got {pore.dtype}")
    if pore.ndim not in AXES:
        raise ValueError(f"pore must be 2D or 3D, got {pore.ndim}D")
    periodic = tuple(bool(p) for p in periodic)
    if len(periodic) != pore.ndim:
        raise ValueError(f"periodic needs one flag per axis ({pore.ndim}), got {len(periodic)}")
    return pore, periodic


def _face_pairs(labels: np.ndarray, axis: int) -> np.ndarray:
    """The distinct (label at index n - 1, label at index 0) pairs of pore voxels facing each
    other across the periodic face of ``axis``, as rows of an (m, 2) array."""
    high = labels.take(-1, axis=axis).ravel()
    low = labels.take(0, axis=axis).ravel()
    both = (high > 0) & (low > 0)
    if not both.any():
        return np.empty((0, 2), dtype=np.int64)
    return np.unique(np.stack([high[both], low[both]], axis=1).astype(np.int64), axis=0)


def _periodic_clusters(pore: np.ndarray, periodic: tuple[bool, ...]) -> tuple[np.ndarray, int, np.ndarray]:
    """Components of ``pore`` joined across its periodic faces, and the axes each wraps along.

    Label the clusters of the non-periodic image (scipy, face connectivity); every cluster is
    a node of a union-find that also keeps, for each node, the shift in periods of its copy
    relative to its parent's copy. A contact between clusters u (at index n - 1 of axis a) and
    v (at index 0) says: v's copy next to u's copy lies one period further along a. Joining
    two trees fixes the shift between their roots; a contact within one tree closes a cycle,
    and a cycle of non-zero net shift means the component reaches its own periodic copy, so
    it is unbounded (percolates) along every axis where the net shift is non-zero.

    Returns
    -------
    components
        0 on solid, 1..n on the components in the raster order of their first voxel.
    n
        The number of components.
    wraps
        (n + 1, dim) booleans: ``wraps[c, a]`` when component c is unbounded along axis a.
    """
    from scipy import ndimage  # on use: `ekflow run` imports this module, not its runs (docs/performance.md, "Start-up")

    dim = pore.ndim
    structure = ndimage.generate_binary_structure(dim, 1)
    clusters, count = ndimage.label(pore, structure=structure)
    parent = np.arange(count + 1)
    shift = np.zeros((count + 1, dim), dtype=np.int64)  # copy of node = copy of parent + shift
    wraps = np.zeros((count + 1, dim), dtype=bool)

    def find(node: int) -> tuple[int, np.ndarray]:
        path = []
        while parent[node] != node:
            path.append(node)
            node = parent[node]
        root = node
        # Compress: walk back from the node nearest the root, summing the shifts to the root.
        total = np.zeros(dim, dtype=np.int64)
        for member in reversed(path):
            total = total + shift[member]
            shift[member] = total
            parent[member] = root
        return root, (shift[path[0]].copy() if path else np.zeros(dim, dtype=np.int64))

    for axis in range(dim):
        if not periodic[axis]:
            continue
        step = np.zeros(dim, dtype=np.int64)
        step[axis] = 1
        for u, v in _face_pairs(clusters, axis):
            root_u, shift_u = find(int(u))
            root_v, shift_v = find(int(v))
            # copy(root_v) = copy(root_u) + shift_u + step - shift_v
            between = shift_u + step - shift_v
            if root_u == root_v:
                wraps[root_u] |= between != 0
            elif root_u < root_v:  # the smaller label stays the root: raster order survives
                parent[root_v], shift[root_v] = root_u, between
                wraps[root_u] |= wraps[root_v]
            else:
                parent[root_u], shift[root_u] = root_v, -between
                wraps[root_v] |= wraps[root_u]

    roots = parent.copy()
    while True:  # point every node at its root (the unions above left chains)
        above = parent[roots]
        if np.array_equal(above, roots):
            break
        roots = above
    is_root = roots == np.arange(count + 1)
    is_root[0] = False
    renumber = np.cumsum(is_root)  # root label -> 1..n in increasing label order
    n = int(renumber[-1]) if count else 0
    components = renumber[roots][clusters]
    component_wraps = np.zeros((n + 1, dim), dtype=bool)
    component_wraps[renumber[is_root]] = wraps[is_root]
    return components.astype(np.int32 if n < 2**31 - 1 else np.int64), n, component_wraps


def pore_components(pore: np.ndarray, periodic: Sequence[bool]) -> tuple[np.ndarray, int]:
    """Connected components of the pore space, joined across the periodic faces.

    Parameters
    ----------
    pore
        Boolean mask, ``True`` on pore voxels, 2D (y, x) or 3D (z, y, x).
    periodic
        One flag per array axis: when ``periodic[a]`` the voxels at index 0 and n - 1 of axis
        a are face neighbours.

    Returns
    -------
    components
        Integer array of ``pore``'s shape: 0 on solid, 1..n on the components (face
        connectivity: 4 neighbours in 2D, 6 in 3D), numbered in the raster order of their
        first voxel.
    n
        The number of components.
    """
    pore, periodic = _check_mask(pore, periodic)
    components, n, _ = _periodic_clusters(pore, periodic)
    return components, n


def _spanning_ids(components: np.ndarray, axis: int) -> np.ndarray:
    low = np.unique(components.take(0, axis=axis))
    high = np.unique(components.take(-1, axis=axis))
    both = np.intersect1d(low, high)
    return both[both > 0]


def percolating_components(components: np.ndarray, n: int, axis: int, periodic: Sequence[bool]) -> np.ndarray:
    """The components that connect across the image along ``axis``.

    Parameters
    ----------
    components, n
        The components and their number from :func:`pore_components` with the same
        ``periodic``.
    axis
        The array axis of the flow.
    periodic
        One flag per array axis, as given to :func:`pore_components`.

    Returns
    -------
    numpy.ndarray
        The sorted ids (1..n) of the percolating components. Along a periodic ``axis`` a
        component percolates when it reaches its own periodic copy along that axis (a cycle
        through the periodic faces of non-zero net shift along ``axis``): touching both faces
        is not enough. Along a walled ``axis`` it percolates when it touches both faces
        (index 0 and n - 1); the other periodic axes still join components.
    """
    components = np.asarray(components)
    pore, periodic = _check_mask(components > 0, periodic)
    if not -pore.ndim <= axis < pore.ndim:
        raise ValueError(f"axis {axis} is not an axis of a {pore.ndim}D image")
    axis %= pore.ndim
    if not periodic[axis]:
        return _spanning_ids(components, axis).astype(np.int64)
    recomputed, count, wraps = _periodic_clusters(pore, periodic)
    if count != n:
        raise ValueError(f"components has {count} components with these periodic flags, n says {n}")
    # Each recomputed component is one of the given ones: map its wrap flag onto their ids.
    given = np.zeros(count + 1, dtype=np.int64)
    given[recomputed.ravel()] = components.ravel()
    return np.sort(given[1:][wraps[1:, axis]])


def check_percolation(
    pore: np.ndarray, flow_axis: str, periodic: Sequence[bool]
) -> tuple[np.ndarray, np.ndarray, int]:
    """Find the components that carry flow along ``flow_axis``; refuse an image with none.

    Parameters
    ----------
    pore
        Boolean mask, ``True`` on pore voxels, 2D (y, x) or 3D (z, y, x).
    flow_axis
        ``"x"``, ``"y"`` or (3D) ``"z"``.
    periodic
        One flag per array axis, see :func:`pore_components`.

    Returns
    -------
    components
        The components of :func:`pore_components`.
    kept_ids
        The sorted ids of the components that percolate along ``flow_axis``.
    n_isolated
        The number of components that do not: closed pores and dead clusters.

    Raises
    ------
    ImageError
        No component percolates along ``flow_axis``.
    ParameterError
        ``flow_axis`` is not an axis of the image.
    """
    pore, periodic = _check_mask(pore, periodic)
    axis = axis_index(flow_axis, pore.ndim)
    letter = AXES[pore.ndim][axis]
    components, n, wraps = _periodic_clusters(pore, periodic)
    if periodic[axis]:
        kept = np.flatnonzero(wraps[:, axis]).astype(np.int64)
    else:
        kept = _spanning_ids(components, axis).astype(np.int64)
    if kept.size == 0:
        how = f"through the periodic {letter} boundary" if periodic[axis] else f"between the two {letter} faces"
        clusters = f"{n} pore cluster{'' if n == 1 else 's'}"
        raise ImageError(
            f"no connected pore path along the {letter} axis ({clusters}, none connects {how}); "
            f"allowed: an image whose pore space connects {how}"
        )
    return components, kept, n - int(kept.size)
