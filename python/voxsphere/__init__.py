"""voxsphere: segmented 3-D objects -> bijective sphere maps -> spherical harmonics.

The engine of the ``voxsphere`` command line, called from Python with numpy arrays in and out:

>>> import numpy as np, voxsphere
>>> mask = np.zeros((40, 30, 20), bool)
>>> x, y, z = np.ogrid[:40, :30, :20]
>>> mask[((x - 19.5) / 16) ** 2 + ((y - 14.5) / 11) ** 2 + ((z - 9.5) / 7) ** 2 <= 1] = True
>>> r = voxsphere.parameterize(mask, spacing=(1.0, 1.0, 2.0),
...                            config={"sh.error_degrees": [5, 10, 12], "sh.degree": 12})
>>> r.metrics["flips"], r.coefficients.shape
(0, (169, 3))

Arrays: ``mask[i, j, k]`` is voxel (i, j, k) of the image, axis 0 the image's x (the fastest
axis of the file, NIfTI's i), axis 1 its y, axis 2 its z: the order of ``nibabel``'s
``np.asanyarray(img.dataobj)``. ``spacing`` is the voxel size along those axes
(``img.header.get_zooms()[:3]``). Physical coordinates are
``origin + direction @ (spacing * index)``, voxel centres at integer indices; by default origin
0 and the identity direction (``frame_from_nifti`` gives the command line's frame of a NIfTI).

``config`` is a dict of the dotted keys of ``voxsphere run --set`` (``{"param.method":
"hierarchy"}``), applied and checked in order as ``--set`` options are, or the path of a TOML
config file; ``default_config()`` lists every key.
Computations release the GIL and run on the engine's TBB threads. Errors are
``voxsphere.Error`` subclasses carrying the command line's one-line message. The reference is
``docs/python.md``.
"""

from __future__ import annotations

import json
import math
import os
import warnings
from typing import Any, Mapping, Sequence

import numpy as np

from . import _voxsphere
from ._voxsphere import (
    ConfigError,
    Error,
    InvalidInput,
    IoError,
    NumericalError,
    TopologyError,
)

__version__: str = _voxsphere.__version__
"""The version string of the engine (the same as ``voxsphere --version``)."""

__all__ = [
    "__version__",
    "parameterize",
    "run",
    "Result",
    "Store",
    "frame_from_affine",
    "frame_from_nifti",
    "default_config",
    "Error",
    "InvalidInput",
    "ConfigError",
    "TopologyError",
    "IoError",
    "NumericalError",
]

# Index columns that name an object rather than measure it (left out of Result.metrics).
_IDENTITY = ("id", "source", "label", "status", "reason", "failed_stage", "method",
             "method_reason", "metadata", "rank", "host")


class Result:
    """One object's surface, sphere map, SH coefficients, descriptor and quality figures.

    Returned by :func:`parameterize` and :meth:`Store.object`.

    Attributes:
        vertices: ``(V, 3)`` float64, the voxel-face surface's vertices in physical units.
        triangles: ``(F, 3)`` int32, vertex indices, counter-clockwise seen from outside.
        sphere: ``(V, 3)`` float64, each vertex's image on the unit sphere (unit vectors; same
            order as ``vertices``).
        theta, phi: ``(V,)`` float64, latitude in [0, pi] and longitude of each vertex.
        coefficients: ``((L+1)**2, 3)`` float64, SH coefficients of x, y, z; row ``l*l + l + m``
            (real basis, ``docs/store_format.md``).
        normalized_coefficients: the same in the canonical frame (translation, scale and
            orientation removed; empty when descriptors are disabled).
        descriptor: ``(D,)`` float32, the rotation-invariant descriptor (a store matrix row).
        sh_degree: the fitted degree L (-1: none).
        metrics: dict of the ``voxsphere inspect --json`` figures: ``flips``,
            ``area_distortion``, ``length_distortion``, ``area_ratio_min``, ``area_ratio_max``,
            ``area_ratio_outside``, ``spherical_area_sum``, ``surface_area``, ``stretch_l2``,
            ``stretch_linf``, ``voxels``, ``reconstruction_rms_L<d>``, ``heldback_rms_L<d>``
            (the fit's error at the triangle centroids, points it did not see),
            ``stage_seconds``, ... (NaN where not computed or not in the store).
        method: the parameterization used (``harmonic``, ``convex``, ``hierarchy``, ...).
        method_reason: why ``param.method=auto`` chose it (empty for a fixed method).
        status: ``"done"``, or ``"failed"`` for a failure record read from a store.
        reason, failed_stage: why and where a failed object failed (empty when done).
        id, label: the object's id and label (a store's; ``""`` and the label given for
            :func:`parameterize`).
        spacing, origin, direction: the physical frame of the voxels (3, 3 and 3x3; the
            direction's columns are the array axes' directions).
    """

    def __init__(self, fields: Mapping[str, Any]):
        self.id: str = fields["id"]
        self.label: int = fields["label"]
        self.status: str = fields["status"]
        self.reason: str = fields["reason"]
        self.failed_stage: str = fields["failed_stage"]
        self.method: str = fields["method"]
        self.method_reason: str = fields["method_reason"]
        self.vertices: np.ndarray = fields["vertices"]
        self.triangles: np.ndarray = fields["triangles"]
        self.sphere: np.ndarray = fields["sphere"]
        self.theta: np.ndarray = fields["theta"]
        self.phi: np.ndarray = fields["phi"]
        self.sh_degree: int = fields["sh_degree"]
        self.coefficients: np.ndarray = fields["coefficients"]
        self.normalized_coefficients: np.ndarray = fields["normalized_coefficients"]
        self.descriptor: np.ndarray = fields["descriptor"]
        spacing, origin, direction = fields["frame"]
        self.spacing: tuple = tuple(spacing)
        self.origin: tuple = tuple(origin)
        self.direction: np.ndarray = direction
        row = json.loads(fields["metrics_json"])
        self.metrics: dict = {k: (math.nan if v is None else v)
                              for k, v in row.items() if k not in _IDENTITY}

    def reconstruct(self, degree: int, level: int = 5) -> tuple[np.ndarray, np.ndarray]:
        """The SH expansion truncated at ``degree``, evaluated on an icosphere.

        Args:
            degree: truncation degree, 0..``sh_degree``.
            level: icosphere subdivisions (``10 * 4**level + 2`` vertices), 0..10.

        Returns:
            ``(vertices, triangles)``: ``(V, 3)`` float64 in physical units and ``(F, 3)``
            int32, a closed mesh (outward when the map is bijective), as ``voxsphere export
            --what reconstruction`` writes it.

        Raises:
            InvalidInput: a degree outside 0..sh_degree or a level outside 0..10.
        """
        if self.sh_degree < 0:
            raise InvalidInput(f"object '{self.id}': no coefficients ({self.status}: "
                               f"{self.reason})")
        return _voxsphere._reconstruct(self.coefficients, self.sh_degree, int(degree),
                                       int(level))

    def __repr__(self) -> str:
        if self.status != "done":
            return f"<voxsphere.Result {self.id!r} {self.status}: {self.reason}>"
        return (f"<voxsphere.Result {self.id!r} {self.method}: {len(self.vertices)} vertices, "
                f"{self.metrics.get('flips')} flips, D_A {self.metrics.get('area_distortion'):.3g}, "
                f"degree {self.sh_degree}>")


def _toml_value(key: str, value: Any) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return "nan" if math.isnan(v) else ("inf" if v == math.inf else
                                            "-inf" if v == -math.inf else repr(v))
    if isinstance(value, str):
        return json.dumps(value)  # a TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(key, v) for v in value) + "]"
    raise ConfigError(f"--set {key}: value {value!r} of type {type(value).__name__} "
                      "(bool, int, float, str or a list of them)")


def _config_args(config: Mapping[str, Any] | str | os.PathLike | None) -> tuple[str, list[str]]:
    """(config file, ["key=value", ...]) of a config argument."""
    if config is None:
        return "", []
    if isinstance(config, (str, os.PathLike)):
        return os.fspath(config), []
    if not isinstance(config, Mapping):
        raise ConfigError(f"config: a dict of dotted keys or a TOML file path, not "
                          f"{type(config).__name__}")
    sets = []
    for key, value in config.items():
        if not isinstance(key, str):
            raise ConfigError(f"config: key {key!r} is not a string")
        sets.append(f"{key}={_toml_value(key, value)}")
    return "", sets


def _triple(name: str, values: Any) -> list[float]:
    try:
        out = [float(v) for v in np.asarray(values, dtype=float).reshape(-1)]
    except (TypeError, ValueError) as e:
        raise InvalidInput(f"{name}: {values!r} is not 3 numbers") from e
    if len(out) != 3:
        raise InvalidInput(f"{name}: {len(out)} values; 3 are needed (one per array axis)")
    return out


def _frame(spacing: Any, origin: Any, direction: Any) -> tuple[list, list, list]:
    s = _triple("spacing", spacing)
    o = [0.0, 0.0, 0.0] if origin is None else _triple("origin", origin)
    if direction is None:
        d = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    else:
        try:
            d = np.asarray(direction, dtype=float)
        except (TypeError, ValueError) as e:
            raise InvalidInput(f"direction: {direction!r} is not a 3x3 matrix") from e
        if d.shape != (3, 3):
            raise InvalidInput(f"direction: shape {d.shape}; a 3x3 matrix is needed")
        d = [float(v) for v in d.reshape(-1)]
    return s, o, d


def _mask_array(mask: Any) -> np.ndarray:
    if not isinstance(mask, np.ndarray):
        try:
            mask = np.asarray(mask)
        except (TypeError, ValueError) as e:
            raise InvalidInput(f"mask: {type(mask).__name__} is not an array") from e
    if mask.ndim != 3:
        raise InvalidInput(f"mask: {mask.ndim}-D array of shape {mask.shape}; a 3-D array is "
                           "needed")
    if mask.dtype.kind not in "biuf":
        raise InvalidInput(f"mask: dtype {mask.dtype}; a bool, integer or integer-valued float "
                           "array is needed")
    if not mask.dtype.isnative:  # e.g. a big-endian NIfTI's array
        mask = mask.astype(mask.dtype.newbyteorder("="))
    return np.asfortranarray(mask)  # x fastest, the engine's voxel order


def _label(label: Any) -> int:
    if label is None:
        return 0
    if isinstance(label, (bool, np.bool_)) or not isinstance(label, (int, np.integer)):
        raise InvalidInput(f"label: {label!r} is not an integer")
    return int(label)


def parameterize(mask: np.ndarray, spacing: Sequence[float] = (1.0, 1.0, 1.0), *,
                 label: int | None = None,
                 config: Mapping[str, Any] | str | os.PathLike | None = None,
                 origin: Sequence[float] | None = None,
                 direction: Any = None) -> Result:
    """Map one object of a 3-D mask or label map onto the sphere and fit spherical harmonics.

    The same pipeline as ``voxsphere run`` for one object (extract, repair, surface, topology,
    sphere map, SH fit, descriptors): the same input, frame and config give the same arrays.

    Args:
        mask: 3-D numpy array, bool, integer, or float with integer values. The object is its
            non-zero voxels, or with ``label`` the voxels equal to it (largest 6-connected
            component, cavities filled, as the command line does). ``mask[i, j, k]`` is voxel
            (i, j, k): axis 0 is the image's x (NIfTI's i, the file's fastest axis), as in
            ``np.asanyarray(nibabel.load(path).dataobj)``.
        spacing: voxel size along the three array axes (``img.header.get_zooms()[:3]``).
        label: the label value of the object in a label map; None (or 0): every non-zero voxel.
        config: dict of dotted config keys as for ``--set`` (``{"param.method": "hierarchy",
            "sh.error_degrees": [5, 10], "sh.degree": 12}``), applied and checked in order
            (each key as one ``--set``: ``sh.error_degrees`` must not exceed ``sh.degree`` at
            any step), or a TOML file path; None: the defaults.
            ``run.threads`` sets the number of threads (0: all cores).
        origin: physical position of voxel (0, 0, 0) (default 0).
        direction: 3x3 matrix whose columns are the physical directions of the array axes
            (default identity). ``frame_from_nifti`` gives the command line's frame.

    Returns:
        The object's :class:`Result` (``status == "done"``).

    Raises:
        InvalidInput: not a 3-D array, a non-integer value, NaN or non-positive spacing, an
            empty mask or label, more voxels than ``input.max_voxels``.
        ConfigError: an unknown key or a bad value in ``config``.
        TopologyError: the object is not a topological sphere (e.g. a torus with
            ``{"repair.mode": "off"}``).
        NumericalError: a stage gave no usable result (e.g. flipped triangles left).
    """
    config_file, sets = _config_args(config)
    values = _mask_array(mask)
    s, o, d = _frame(spacing, origin, direction)
    return Result(_voxsphere._parameterize(values, s, o, d, _label(label), config_file, sets))


def frame_from_affine(affine: Any) -> dict:
    """The command line's physical frame of voxels with this NIfTI affine (RAS, 4x4).

    ITK, which reads files for the command line, uses LPS coordinates where NIfTI's affine is
    RAS: x and y change sign. Returns ``dict(spacing=, origin=, direction=)`` to pass to
    :func:`parameterize` (``parameterize(mask, **frame_from_affine(a))``). For a file, prefer
    :func:`frame_from_nifti`, which picks the affine (qform or sform) as ITK does.
    """
    a = np.asarray(affine, dtype=float)
    if a.shape != (4, 4) or not np.all(np.isfinite(a)):
        raise InvalidInput(f"affine: shape {a.shape}; a finite 4x4 matrix is needed")
    flip = np.diag([-1.0, -1.0, 1.0])
    m = flip @ a[:3, :3]
    spacing = np.linalg.norm(m, axis=0)
    if not np.all(spacing > 0):
        raise InvalidInput("affine: an axis of zero length")
    return {"spacing": tuple(float(v) for v in spacing),
            "origin": tuple(float(v) for v in flip @ a[:3, 3]),
            "direction": m / spacing}


def frame_from_nifti(img: Any) -> dict:
    """The command line's frame of a NIfTI image read by nibabel (``nibabel.load(path)``).

    ITK takes the qform when its code is set and the sform otherwise (nibabel's ``img.affine``
    prefers the sform; files whose two differ exist); the result is :func:`frame_from_affine`
    of that affine, equal to the command line's frame up to rounding. The exact frame of a
    stored object is ``Store.object(id).spacing``, ``.origin``, ``.direction``.
    """
    header = img.header
    affine, code = header.get_qform(coded=True)
    if affine is None or not code:
        affine, code = header.get_sform(coded=True)
    if affine is None or not code:
        affine = header.get_base_affine()
    return frame_from_affine(affine)


def default_config() -> str:
    """The default configuration as TOML text (every key ``config`` accepts, with its value)."""
    return _voxsphere._default_config()


def run(inputs: str | os.PathLike | Sequence[str | os.PathLike], out: str | os.PathLike, *,
        config: Mapping[str, Any] | str | os.PathLike | None = None, threads: int = 0,
        labels: Sequence[int] | None = None, binary: bool = False,
        overwrite: bool = False) -> dict:
    """``voxsphere run INPUTS --out OUT``: every object of the inputs into an HDF5 store.

    The command line's own run: the same store, resumable (a store of the same config is
    completed, its objects skipped; one of another config is refused), objects in parallel on
    TBB threads, the GIL released meanwhile.

    Args:
        inputs: image files, folders (searched recursively) or CSV manifests.
        out: the store to write.
        config: as for :func:`parameterize`.
        threads: worker threads (``--threads``); 0: the config's ``run.threads`` (default: all
            cores).
        labels: only these labels of label maps (``--labels``).
        binary: every non-zero voxel of an image is one object (``--binary``).
        overwrite: replace an existing store (``--overwrite``).

    Returns:
        dict with ``done``, ``failed`` (objects this run computed), ``skipped``,
        ``skipped_failed`` (already in the store, and of them failures), ``exit_code`` (the
        command line's: 0 all done, 3 some objects failed, 1 every object failed), ``seconds``
        and ``store``.

    Raises:
        ConfigError: a bad config, threads or label.
        InvalidInput: no input images found, a bad manifest.
        IoError: the store cannot be written, or belongs to another config.
    """
    if isinstance(inputs, (str, os.PathLike)):
        inputs = [inputs]
    config_file, sets = _config_args(config)
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)):
        raise ConfigError(f"threads: {threads!r} is not an integer")
    label_list = []
    for v in labels or []:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
            raise ConfigError(f"labels: '{v}' is not a positive label")
        label_list.append(int(v))
    return _voxsphere._run([os.fspath(p) for p in inputs], os.fspath(out), config_file, sets,
                           int(threads), label_list, bool(binary), bool(overwrite))


def _columns(rows: list[dict]) -> dict:
    """Rows of dicts as a dict of numpy arrays (numbers as float or int, others as objects)."""
    keys: dict = {}
    for r in rows:
        for k in r:
            keys.setdefault(k, None)
    out = {}
    for k in keys:
        values = [r.get(k) for r in rows]
        present = [v for v in values if v is not None]
        if present and all(isinstance(v, bool) for v in present) and len(present) == len(values):
            out[k] = np.array(values, dtype=bool)
        elif present and all(isinstance(v, int) and not isinstance(v, bool) for v in present) \
                and len(present) == len(values):
            out[k] = np.array(values, dtype=np.int64)
        elif present and all(isinstance(v, (int, float)) for v in present):
            out[k] = np.array([math.nan if v is None else float(v) for v in values])
        elif all(isinstance(v, str) for v in present):
            out[k] = np.array(["" if v is None else v for v in values], dtype=object)
        else:
            out[k] = np.array(values + [None], dtype=object)[:-1]
    return out


class Store:
    """A voxsphere HDF5 store (written by ``voxsphere run`` or :func:`run`), opened for reading.

    Args:
        path: the store's main file.

    Raises:
        IoError: missing, not a voxsphere store, or of another format version.
    """

    def __init__(self, path: str | os.PathLike):
        self.path: str = os.fspath(path)
        self._store = _voxsphere._Store(self.path)
        pending = self._store.pending_parts()
        if pending:
            warnings.warn(f"{self.path}: {pending} more objects are committed but not merged "
                          "yet: run the same run again, or voxsphere compact", stacklevel=2)

    @property
    def config(self) -> str:
        """The store's effective configuration (TOML text)."""
        return self._store.config_toml()

    @property
    def software_version(self) -> str:
        """The voxsphere version that wrote the store."""
        return self._store.software_version()

    def ids(self) -> list[str]:
        """The object ids, in index order (done and failed objects)."""
        return self._store.ids()

    def index(self):
        """The index table: one row per object with ``voxsphere inspect --json``'s fields
        (``id``, ``status``, ``reason``, ``method``, ``vertices``, ``flips``,
        ``area_distortion``, ...; NaN where not computed).

        Returns:
            a ``pandas.DataFrame`` when pandas is installed, else a dict of numpy arrays.
        """
        rows = [json.loads(r) for r in self._store.rows_json()]
        for r in rows:  # the stage times are not in the index rows
            r.pop("stage_seconds", None)
            r.pop("peak_rss_bytes", None)
        try:
            import pandas
        except ImportError:
            return _columns(rows)
        return pandas.DataFrame(rows)

    def object(self, id: str) -> Result:
        """The stored object ``id`` read back as a :class:`Result` (a failed one has
        ``status == "failed"`` and empty arrays).

        Raises:
            InvalidInput: no object of this id.
        """
        return Result(self._store.object(id))

    def descriptors(self) -> tuple[list[str], np.ndarray]:
        """The descriptor matrix: ``(ids, matrix)``, matrix ``(N, D)`` float32, one row per
        object with descriptors (failed objects left out), in index order.

        Raises:
            InvalidInput: the store was written with ``descriptors.enabled = false``.
        """
        return self._store.descriptors()

    def query(self, id_or_mask: str | np.ndarray, k: int = 10, metric: str = "l2", *,
              spacing: Sequence[float] = (1.0, 1.0, 1.0), label: int | None = None,
              origin: Sequence[float] | None = None,
              direction: Any = None, mirror: bool = False,
              refine: int = 0) -> list[tuple[str, float]]:
        """The k stored objects nearest to a stored object or a new mask (``voxsphere query``).

        Exact k-nearest neighbours over the store's descriptors (``descriptors.kind``; for
        ``aligned`` the minimum over the sign patterns of the aligned frame, the 4 rotations or,
        with ``mirror=True``, all 8 including reflections). A mask (as for
        :func:`parameterize`, with ``spacing``, ``label``, ``origin``, ``direction``) runs
        through the store's own config so that its descriptor is comparable; ``label=None`` is
        the mask's only label.

        Args:
            id_or_mask: a stored object id, or a 3-D array.
            k: neighbours to return (>= 1).
            metric: ``"l2"`` or ``"cosine"``.
            mirror: allow reflections (``voxsphere query --mirror``).
            refine: re-rank the ``refine`` nearest by the distance refined over rotations of
                the aligned frame (``voxsphere query --refine``).

        Returns:
            ``[(id, distance), ...]``, nearest first (a stored object finds itself at 0).

        Raises:
            InvalidInput: unknown id, an object without descriptors, a bad mask or metric.
        """
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
            raise InvalidInput(f"k: {k!r} is not an integer")
        if isinstance(id_or_mask, str):
            return self._store.query_id(id_or_mask, int(k), str(metric), bool(mirror),
                                        int(refine))
        values = _mask_array(id_or_mask)
        s, o, d = _frame(spacing, origin, direction)
        lab = -1 if label is None else _label(label)
        return self._store.query_mask(values, s, o, d, lab, int(k), str(metric), bool(mirror),
                                      int(refine))

    def describe(self, id: str, **settings: Any) -> tuple[np.ndarray, np.ndarray]:
        """The descriptor of a stored object under other ``descriptors.*`` settings, computed
        by the pipeline's descriptors stage from the stored surface and coefficients (so that
        descriptor kinds can be compared on one store).

        Args:
            id: a done object of the store.
            settings: ``descriptors`` keys and values, e.g. ``kind="normalized_energies"``,
                ``aligned_degree=5``.

        Returns:
            ``(descriptor, factors)``: the descriptor (D,) float64 and the diagonals of the 8
            sign patterns p = 0..7 (8, D) float32 (``s_k = -1`` where bit k of p is set; the
            rotations are p = 0, 3, 5, 6; all ones for kinds compared without patterns).

        Raises:
            InvalidInput: unknown id, an object not done; ConfigError: a bad setting.
        """
        pairs = [f"descriptors.{k}={v}" for k, v in settings.items()]
        return self._store.describe(id, pairs)

    def stats(self, group_by: str = "label", level: int | None = None) -> dict:
        """Mean shapes per group (``voxsphere stats --group-by``).

        Args:
            group_by: ``label``, ``source``, ``method``, or a column of the run's manifest.
            level: icosphere level of the mean reconstructions (None: the store's
                ``sh.reconstruction_level``).

        Returns:
            ``{group: {"ids", "degree", "coefficients", "mean_volume", "mean_area",
            "vertices", "triangles"}}`` in sorted group order: the mean normalized
            coefficients (truncated to the group's lowest degree) and their reconstruction.

        Raises:
            InvalidInput: no done object with normalized coefficients, or an object without
                the column.
        """
        means = self._store.stats(str(group_by), -1 if level is None else int(level))
        return {g.pop("group"): g for g in means}

    def __repr__(self) -> str:
        return f"<voxsphere.Store {self.path!r}: {len(self.ids())} objects>"
