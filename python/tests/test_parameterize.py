"""voxsphere.parameterize on procedural objects: the map, the fit, the frame, the errors."""
import math

import numpy as np
import pytest

import voxsphere
from conftest import cli, ellipsoid_mask, inspect_json, torus_mask

# Semi-axes in physical units along array axes 0, 1, 2, and the voxel size: the mask is
# anisotropic in voxels (axis 2 has half as many voxels per unit) but not in physical space.
AXES = (14.0, 10.0, 7.0)
SPACING = (1.0, 1.0, 2.0)
SHAPE = (34, 26, 10)
# Low degrees keep the tests fast; sh.error_degrees above sh.degree would be skipped.
DEGREE_4 = {"sh.error_degrees": [4], "sh.degree": 4}
DEGREE_8 = {"sh.error_degrees": [5, 8], "sh.degree": 8}
DEGREE_12 = {"sh.error_degrees": [5, 10, 12], "sh.degree": 12}


@pytest.fixture(scope="module")
def ellipsoid():
    centre = [(n - 1) / 2 for n in SHAPE]
    axes_vox = [a / s for a, s in zip(AXES, SPACING)]
    mask = ellipsoid_mask(SHAPE, centre, axes_vox)
    result = voxsphere.parameterize(mask, SPACING, config=DEGREE_12)
    return mask, np.array(centre) * SPACING, result


def test_ellipsoid_map_is_bijective(ellipsoid):
    _, _, r = ellipsoid
    assert r.status == "done"
    assert r.metrics["flips"] == 0
    assert abs(r.metrics["spherical_area_sum"] - 4 * math.pi) < 1e-9
    norms = np.linalg.norm(r.sphere, axis=1)
    assert np.max(np.abs(norms - 1.0)) < 1e-12
    assert r.sphere.shape == r.vertices.shape and r.vertices.dtype == np.float64
    assert r.triangles.dtype == np.int32 and r.triangles.shape[1] == 3
    assert r.triangles.min() == 0 and r.triangles.max() == len(r.vertices) - 1
    # Every spherical triangle is positively oriented (what "0 flips" means, DESIGN §6).
    a, b, c = (r.sphere[r.triangles[:, i]] for i in range(3))
    assert np.all(np.einsum("ij,ij->i", a, np.cross(b, c)) > 0)
    for key in ("area_distortion", "length_distortion", "area_ratio_min", "area_ratio_max"):
        assert math.isfinite(r.metrics[key])
    assert r.metrics["area_ratio_min"] <= 1.0 <= r.metrics["area_ratio_max"]
    assert r.method and r.method_reason is not None


def test_ellipsoid_vertices_are_physical(ellipsoid):
    mask, centre, r = ellipsoid
    # Voxel corners: index ± 1/2 times the spacing; the extent is the mask's.
    idx = np.argwhere(mask)
    lo = (idx.min(axis=0) - 0.5) * SPACING
    hi = (idx.max(axis=0) + 0.5) * SPACING
    np.testing.assert_allclose(r.vertices.min(axis=0), lo)
    np.testing.assert_allclose(r.vertices.max(axis=0), hi)


def test_ellipsoid_coefficients_reproduce_the_surface(ellipsoid):
    mask, centre, r = ellipsoid
    assert r.sh_degree == 12 and r.coefficients.shape == (13 * 13, 3)
    # Row 0 is c_00 = sqrt(4 pi) x the mean of x over the sphere: the centre for a symmetric map.
    np.testing.assert_allclose(r.coefficients[0] / math.sqrt(4 * math.pi), centre, atol=0.5)
    verts, tris = r.reconstruct(12, level=4)
    assert verts.shape == (10 * 4**4 + 2, 3) and tris.shape == (20 * 4**4, 3)
    # Every vertex of the voxel-face surface is a corner of a voxel whose centre is inside the
    # ellipsoid and of one whose centre is outside, both within half a voxel diagonal h of it:
    # the surface lies within h of the analytic ellipsoid, and a least-squares fit of it lies
    # within h too, on average much closer (measured: max 0.99, mean 0.22 for h = 1.22).
    # Distance to the ellipsoid to first order: |rho - 1| / |grad rho|, rho its implicit radius.
    def distance(points):
        p = points - centre
        rho = np.sqrt(np.sum((p / AXES) ** 2, axis=1))
        return np.abs(rho - 1) * rho / np.linalg.norm(p / np.square(AXES), axis=1)

    h = 0.5 * np.linalg.norm(SPACING)
    assert distance(verts).max() < h and distance(verts).mean() < h / 4
    # The voxel object's volume, within the staircase's share of it (measured 1 %).
    e = tris.astype(int)
    vol = np.sum(np.einsum("ij,ij->i", verts[e[:, 0]], np.cross(verts[e[:, 1]], verts[e[:, 2]]))) / 6
    voxel_volume = mask.sum() * np.prod(SPACING)
    assert abs(vol - voxel_volume) / voxel_volume < 0.03
    # Degree 1 alone is an ellipsoid (an affine image of the sphere): for this object the
    # analytic one, to within the staircase (measured 0.37).
    v1, _ = r.reconstruct(1, level=4)
    assert distance(v1).max() < h / 2
    with pytest.raises(voxsphere.InvalidInput):
        r.reconstruct(13)


def test_the_same_input_gives_the_same_result_at_any_thread_count():
    mask = ellipsoid_mask((20, 16, 12), (9.5, 7.5, 5.5), (8, 6, 4.5))
    one = voxsphere.parameterize(mask, config={"run.threads": 1, **DEGREE_8})
    two = voxsphere.parameterize(mask.astype(np.int16), config={"run.threads": 2, **DEGREE_8})
    for name in ("vertices", "triangles", "sphere", "coefficients", "descriptor"):
        assert np.array_equal(getattr(one, name), getattr(two, name)), name


def test_label_selects_one_object_of_a_label_map():
    labels = np.zeros((30, 20, 20), np.int32)
    labels[ellipsoid_mask(labels.shape, (7, 9.5, 9.5), (5, 6, 6))] = 3
    labels[ellipsoid_mask(labels.shape, (21, 9.5, 9.5), (6, 4, 4))] = 7
    three = voxsphere.parameterize(labels, label=3, config=DEGREE_4)
    seven = voxsphere.parameterize(labels, label=7, config=DEGREE_4)
    assert three.label == 3 and seven.label == 7
    assert three.vertices[:, 0].max() < 14 and seven.vertices[:, 0].min() > 14
    # A C-ordered copy, a Fortran-ordered one and a big-endian one are the same voxels.
    for copy in (np.ascontiguousarray(labels), np.asfortranarray(labels),
                 labels.astype(">i2"), labels[::1, ::-1, :][:, ::-1, :]):
        again = voxsphere.parameterize(copy, label=7, config=DEGREE_4)
        assert np.array_equal(seven.vertices, again.vertices)
        assert np.array_equal(seven.coefficients, again.coefficients)
    with pytest.raises(voxsphere.InvalidInput, match="label 5: empty mask"):
        voxsphere.parameterize(labels, label=5)


def test_origin_and_direction_place_the_vertices():
    mask = ellipsoid_mask((16, 14, 12), (7.5, 6.5, 5.5), (6, 5, 4))
    plain = voxsphere.parameterize(mask, config=DEGREE_4)
    direction = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    moved = voxsphere.parameterize(mask, origin=(10, 20, 30), direction=direction,
                                   config=DEGREE_4)
    np.testing.assert_allclose(moved.vertices, plain.vertices @ direction.T + [10, 20, 30],
                               atol=1e-9)
    assert moved.metrics["flips"] == 0


def test_torus_without_repair_is_a_topology_error(binary, tmp_path):
    mask = torus_mask()
    with pytest.raises(voxsphere.TopologyError) as caught:
        voxsphere.parameterize(mask, config={"repair.mode": "off"})
    message = str(caught.value)
    assert "\n" not in message and message
    # The message is the command line's for the same object: "<stage>: <reason>".
    nib = pytest.importorskip("nibabel")
    path = tmp_path / "torus.nii.gz"
    nib.save(nib.Nifti1Image(mask.astype(np.uint8), np.eye(4)), str(path))
    store = tmp_path / "torus.h5"
    cli(binary, "run", path, "--out", store, "--set", "repair.mode=off", "--quiet", check=False)
    row = inspect_json(binary, store)["torus"]
    assert row["status"] == "failed"
    assert message == f"{row['failed_stage']}: {row['reason']}"
    # With the default repair the torus is mapped.
    assert voxsphere.parameterize(mask, config=DEGREE_4).metrics["flips"] == 0


@pytest.mark.parametrize("mask, kwargs, error, text", [
    (np.ones((8, 8), bool), {}, voxsphere.InvalidInput, "2-D array"),
    (np.ones((3, 3, 3, 3), bool), {}, voxsphere.InvalidInput, "4-D array"),
    (np.zeros((8, 8, 8), bool), {}, voxsphere.InvalidInput, "empty mask"),
    (np.full((4, 4, 4), 0.5), {}, voxsphere.InvalidInput, "non-integer value 0.5"),
    (np.full((4, 4, 4), 2**40, np.int64), {}, voxsphere.InvalidInput, "int32 label range"),
    (np.array([[["a"]]]), {}, voxsphere.InvalidInput, "dtype"),
    (np.ones((4, 4, 4), bool), {"spacing": (1.0, math.nan, 1.0)}, voxsphere.InvalidInput,
     "invalid voxel spacing nan along axis 1"),
    (np.ones((4, 4, 4), bool), {"spacing": (1.0, 0.0, 1.0)}, voxsphere.InvalidInput,
     "invalid voxel spacing 0"),
    (np.ones((4, 4, 4), bool), {"spacing": (1.0, 1.0)}, voxsphere.InvalidInput, "3 are needed"),
    (np.ones((4, 4, 4), bool), {"origin": (0, math.inf, 0)}, voxsphere.InvalidInput,
     "origin is not finite"),
    (np.ones((4, 4, 4), bool), {"direction": np.eye(2)}, voxsphere.InvalidInput, "3x3"),
    (np.ones((4, 4, 4), bool), {"label": -2}, voxsphere.InvalidInput, "label -2"),
    (np.ones((4, 4, 4), bool), {"label": 1.5}, voxsphere.InvalidInput, "not an integer"),
    (np.ones((4, 4, 4), bool), {"config": {"sh.degre": 12}}, voxsphere.ConfigError,
     "unknown key 'sh.degre'"),
    (np.ones((4, 4, 4), bool), {"config": {"sh.degree": "twelve"}}, voxsphere.ConfigError,
     "sh.degree"),
    (np.ones((4, 4, 4), bool), {"config": {"sh.error_degrees": [5, -1]}}, voxsphere.ConfigError,
     "sh.error_degrees: degree -1 outside"),
    (np.ones((4, 4, 4), bool), {"config": {"param.method": "magic"}}, voxsphere.ConfigError,
     "unknown method 'magic'"),
    (np.ones((4, 4, 4), bool), {"config": {"sh.degree": object()}}, voxsphere.ConfigError,
     "of type object"),
    (np.ones((4, 4, 4), bool), {"config": 12}, voxsphere.ConfigError, "dict of dotted keys"),
    (np.ones((4, 4, 4), bool), {"config": "/nonexistent/config.toml"}, voxsphere.ConfigError,
     "/nonexistent/config.toml"),
])
def test_bad_input_raises_the_right_error(mask, kwargs, error, text):
    with pytest.raises(error, match=text.replace("(", r"\(").replace(")", r"\)")) as caught:
        voxsphere.parameterize(mask, **kwargs)
    assert isinstance(caught.value, voxsphere.Error)
    assert "\n" not in str(caught.value)


def test_errors_form_a_hierarchy():
    for cls in (voxsphere.InvalidInput, voxsphere.ConfigError, voxsphere.TopologyError,
                voxsphere.IoError, voxsphere.NumericalError):
        assert issubclass(cls, voxsphere.Error)
    assert issubclass(voxsphere.InvalidInput, ValueError)
    assert issubclass(voxsphere.ConfigError, ValueError)


def test_version_is_the_command_lines(binary):
    out = cli(binary, "--version").stdout.strip()
    assert voxsphere.__version__ and out.endswith(voxsphere.__version__)


def test_config_values_of_every_type():
    mask = ellipsoid_mask((14, 12, 10), (6.5, 5.5, 4.5), (5, 4, 3.5))
    r = voxsphere.parameterize(mask, config={"sh.error_degrees": [2, 6],
                                             "sh.degree": np.int64(6),
                                             "optimize.enabled": True,
                                             "sh.regularization": 1e-7,
                                             "param.method": "harmonic"})
    assert r.sh_degree == 6 and r.method == "harmonic"
    assert "reconstruction_rms_L2" in r.metrics and "reconstruction_rms_L6" in r.metrics
    assert "degree = 20" in voxsphere.default_config()


def test_python_threads_run_parameterize_concurrently_with_the_same_results():
    from concurrent.futures import ThreadPoolExecutor

    mask = ellipsoid_mask((24, 20, 16), (11.5, 9.5, 7.5), (10, 8, 6))
    alone = voxsphere.parameterize(mask, config=DEGREE_8)
    with ThreadPoolExecutor(3) as pool:
        results = list(pool.map(lambda _: voxsphere.parameterize(mask, config=DEGREE_8),
                                range(3)))
    for r in results:
        assert np.array_equal(r.sphere, alone.sphere)
        assert np.array_equal(r.coefficients, alone.coefficients)
