"""voxsphere.Store on a store written by the command line, and voxsphere.run."""
import json
import math

import h5py
import numpy as np
import pytest

import voxsphere
from conftest import cli, ellipsoid_mask, inspect_json


def test_store_reads_what_the_command_line_wrote(binary, demo_store):
    store_path, _ = demo_store
    store = voxsphere.Store(store_path)
    rows = inspect_json(binary, store_path)
    assert store.ids() == list(rows)
    assert {"ellipsoid", "cube_concavity", "bar", "bent_bar", "protrusions"} <= set(store.ids())
    assert store.software_version == voxsphere.__version__
    # The index: inspect --json's fields, value for value.
    index = store.index()
    assert list(index["id"]) == store.ids()
    for i, (oid, row) in enumerate(rows.items()):
        for key in ("status", "method", "vertices", "triangles", "flips", "area_distortion",
                    "area_ratio_min", "area_ratio_max", "length_distortion"):
            value = index[key][i]
            if isinstance(row[key], float):
                assert value == pytest.approx(row[key], rel=0, abs=0), (oid, key)
            else:
                assert value == row[key], (oid, key)


def test_store_object_arrays_are_the_stored_datasets(demo_store):
    store_path, _ = demo_store
    store = voxsphere.Store(store_path)
    r = store.object("bent_bar")
    assert r.status == "done" and r.id == "bent_bar"
    # An independent reader (h5py, docs/store_format.md): the object's slices of the datasets.
    with h5py.File(store_path, "r") as f:
        ids = [s.decode() if isinstance(s, bytes) else s for s in f["index/id"][:]]
        i = ids.index("bent_bar")
        col = lambda name: f["index/" + name][i]
        v0, nv = col("vertex_offset"), col("vertices")
        t0, nt = col("triangle_offset"), col("triangles")
        assert np.array_equal(r.vertices, f["surface/vertices"][v0:v0 + nv])
        assert np.array_equal(r.triangles, f["surface/triangles"][t0:t0 + nt])
        s0, ns = col("sphere_offset"), col("sphere_count")
        assert np.array_equal(r.sphere, f["sphere/points"][s0:s0 + ns])
        c0, nc = col("coefficient_offset"), col("coefficient_count")
        assert np.array_equal(r.coefficients, f["sh/coefficients"][c0:c0 + nc])
        assert np.array_equal(r.descriptor, f["descriptors/matrix"][i])
        assert r.metrics["flips"] == col("flips")
    assert r.triangles.dtype == np.int32
    assert r.coefficients.shape == ((r.sh_degree + 1) ** 2, 3)
    verts, tris = r.reconstruct(r.sh_degree, level=3)
    assert verts.shape == (642, 3) and tris.shape == (1280, 3)
    with pytest.raises(voxsphere.InvalidInput, match="no object 'nope'"):
        store.object("nope")


def test_record_has_the_stretch_and_heldback_errors(demo_store):
    store_path, _ = demo_store
    r = voxsphere.Store(store_path).object("bent_bar")
    with h5py.File(store_path, "r") as f:
        ids = [s.decode() if isinstance(s, bytes) else s for s in f["index/id"][:]]
        i = ids.index("bent_bar")
        assert r.metrics["stretch_l2"] == f["index/stretch_l2"][i]
        assert r.metrics["stretch_linf"] == f["index/stretch_linf"][i]
        o, c = f["index/recon_offset"][i], f["index/recon_count"][i]
        degrees = f["reconstruction/degree"][o:o + c]
        held = f["reconstruction/heldback_rms_voxels"][o:o + c]
        for d, h in zip(degrees, held):
            assert r.metrics[f"heldback_rms_voxels_L{d}"] == h
    # An isometry up to scale has L2 stretch 1; the max is at least the mean.
    assert 1.0 <= r.metrics["stretch_l2"] <= r.metrics["stretch_linf"]
    top = max(int(k.rsplit("L", 1)[1]) for k in r.metrics if k.startswith("heldback_rms_L"))
    assert r.metrics[f"heldback_rms_L{top}"] > 0.0


def test_parameterize_of_the_phantom_file_equals_the_stored_object(demo_store):
    nib = pytest.importorskip("nibabel")
    store_path, phantoms = demo_store
    stored = voxsphere.Store(store_path).object("cube_concavity")
    img = nib.load(str(phantoms / "cube_concavity.nii.gz"))
    mask = np.asanyarray(img.dataobj)
    r = voxsphere.parameterize(mask, stored.spacing, origin=stored.origin,
                               direction=stored.direction)
    for name in ("vertices", "triangles", "sphere", "coefficients", "descriptor"):
        assert np.array_equal(getattr(r, name), getattr(stored, name)), name
    assert r.method == stored.method


def test_descriptors_and_query_match_the_command_line(binary, demo_store):
    store_path, phantoms = demo_store
    store = voxsphere.Store(store_path)
    ids, matrix = store.descriptors()
    assert matrix.dtype == np.float32 and matrix.shape[0] == len(ids) > 0
    with h5py.File(store_path, "r") as f:
        stored = f["descriptors/matrix"][:]
    done = [i for i, oid in enumerate(store.ids()) if oid in ids]
    assert np.array_equal(matrix, stored[done])
    found = store.query("ellipsoid", k=3)
    out = cli(binary, "query", store_path, "--id", "ellipsoid", "-k", 3, "--json").stdout
    expected = [json.loads(line) for line in out.splitlines()]
    assert [oid for oid, _ in found] == [e["id"] for e in expected]
    assert [d for _, d in found] == pytest.approx([e["distance"] for e in expected], rel=1e-12)
    assert found[0] == ("ellipsoid", 0.0)
    # The exact neighbours by hand: the minimum over the 4 rotation sign patterns of the L2
    # distance (the default descriptors are aligned).
    row = matrix[ids.index("ellipsoid")].astype(np.float64)
    _, factors = store.describe("ellipsoid")
    X = matrix.astype(np.float64)
    dist = np.min([np.linalg.norm(X - row * factors[p], axis=1) for p in (0, 3, 5, 6)], axis=0)
    by_hand = sorted(zip(dist, ids))[:3]
    assert [oid for _, oid in by_hand] == [oid for oid, _ in found]
    assert [d for d, _ in by_hand] == pytest.approx([d for _, d in found], rel=1e-5, abs=1e-6)
    cosine = store.query("bar", k=2, metric="cosine")
    assert cosine[0][0] == "bar" and len(cosine) == 2
    with pytest.raises(voxsphere.InvalidInput, match="metric"):
        store.query("bar", metric="manhattan")


def test_describe_mirror_refine_and_explain(binary, demo_store):
    store_path, _ = demo_store
    store = voxsphere.Store(store_path)
    d, factors = store.describe("bent_bar")
    stored_ids, stored = store.descriptors()
    assert np.allclose(d, stored[stored_ids.index("bent_bar")], rtol=1e-6, atol=1e-6)
    assert factors.shape == (8, d.size) and set(np.unique(factors)) <= {-1.0, 1.0}
    e, ef = store.describe("bent_bar", kind="normalized_energies", degree=6)
    assert e.shape == (7,) and np.all(ef == 1.0)
    with pytest.raises(voxsphere.ConfigError, match="descriptors.kind"):
        store.describe("bent_bar", kind="pca")
    # Mirror allows more patterns: never farther; refine re-ranks (the object itself stays at 0).
    plain = dict(store.query("bent_bar", k=5))
    mirror = dict(store.query("bent_bar", k=5, mirror=True))
    assert all(mirror[i] <= plain[i] + 1e-9 for i in plain if i in mirror)
    refined = store.query("bent_bar", k=3, refine=5)
    assert refined[0] == ("bent_bar", 0.0) and len(refined) == 3
    out = cli(binary, "query", store_path, "--id", "bent_bar", "-k", 3, "--refine", 5,
              "--json").stdout
    assert [json.loads(x)["id"] for x in out.splitlines()] == [i for i, _ in refined]
    # explain: the parts add up to the distance (the search sums in float, explain in double);
    # every hit names its sign pattern.
    out = cli(binary, "query", store_path, "--id", "bent_bar", "-k", 4, "--mirror", "--explain",
              "--json").stdout
    for line in out.splitlines():
        j = json.loads(line)
        assert j["pattern"].startswith("diag(")
        assert j["size"] + j["shape"] + j["low"] + j["high"] == pytest.approx(j["distance"],
                                                                              rel=1e-6, abs=1e-9)
    with pytest.raises(voxsphere.InvalidInput, match="refine"):
        store.query("bent_bar", refine=-1)


def test_query_by_mask_matches_the_command_lines_input_query(binary, demo_store):
    nib = pytest.importorskip("nibabel")
    store_path, phantoms = demo_store
    path = phantoms / "protrusions.nii.gz"
    img = nib.load(str(path))
    stored = voxsphere.Store(store_path).object("protrusions")
    found = voxsphere.Store(store_path).query(np.asanyarray(img.dataobj), k=2,
                                              spacing=stored.spacing, origin=stored.origin,
                                              direction=stored.direction)
    out = cli(binary, "query", store_path, "--input", path, "-k", 2, "--json").stdout
    expected = [json.loads(line) for line in out.splitlines()]
    assert [oid for oid, _ in found] == [e["id"] for e in expected]
    assert [d for _, d in found] == pytest.approx([e["distance"] for e in expected], rel=1e-12)
    refined = voxsphere.Store(store_path).query(np.asanyarray(img.dataobj), k=2, refine=4,
                                                spacing=stored.spacing, origin=stored.origin,
                                                direction=stored.direction)
    out = cli(binary, "query", store_path, "--input", path, "-k", 2, "--refine", 4,
              "--json").stdout
    expected = [json.loads(line) for line in out.splitlines()]
    assert [oid for oid, _ in refined] == [e["id"] for e in expected]
    assert [d for _, d in refined] == pytest.approx([e["distance"] for e in expected], rel=1e-12)
    assert found[0][0] == "protrusions" and found[0][1] == pytest.approx(0.0, abs=1e-6)


def test_stats_are_the_command_lines(binary, demo_store):
    store_path, _ = demo_store
    groups = voxsphere.Store(store_path).stats(group_by="method")
    out = cli(binary, "stats", store_path, "--group-by", "method", "--json").stdout
    expected = {e["group"]: e for e in map(json.loads, out.splitlines())}
    assert list(groups) == list(expected)
    for name, g in groups.items():
        assert g["ids"] == expected[name]["ids"]
        assert g["mean_volume"] == pytest.approx(expected[name]["mean_volume"], rel=1e-12)
        assert g["coefficients"].shape == ((g["degree"] + 1) ** 2, 3)
        assert g["vertices"].shape[1] == 3 and g["triangles"].dtype == np.int32
    with pytest.raises(voxsphere.InvalidInput, match="no column 'site'"):
        voxsphere.Store(store_path).stats(group_by="site")


def test_index_without_pandas_is_a_dict_of_arrays(demo_store, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_pandas(name, *args, **kwargs):
        if name == "pandas":
            raise ImportError("no pandas")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    index = voxsphere.Store(demo_store[0]).index()
    assert isinstance(index, dict)
    assert index["flips"].dtype == np.int64 and np.all(index["flips"] == 0)
    assert index["area_distortion"].dtype == np.float64
    assert list(index["id"]) == voxsphere.Store(demo_store[0]).ids()


def test_run_is_the_command_lines_run(binary, demo_store, tmp_path):
    store_path, phantoms = demo_store
    inputs = sorted(phantoms.glob("*.nii.gz"))
    out = tmp_path / "py.h5"
    counts = voxsphere.run([str(p) for p in inputs], out, threads=2)
    assert counts["done"] == len(inputs) and counts["failed"] == 0
    assert counts["exit_code"] == 0 and counts["store"] == str(out)
    # Resumable: a second run skips every object.
    again = voxsphere.run(phantoms, out)
    assert again["done"] == 0 and again["skipped"] == len(inputs) and again["exit_code"] == 0
    # The same store as the command line's demo run (same inputs, default config).
    mine, theirs = voxsphere.Store(out), voxsphere.Store(store_path)
    assert sorted(mine.ids()) == sorted(theirs.ids())
    for oid in mine.ids():
        a, b = mine.object(oid), theirs.object(oid)
        for name in ("vertices", "triangles", "sphere", "coefficients", "descriptor"):
            assert np.array_equal(getattr(a, name), getattr(b, name)), (oid, name)
    # Another config into the same store is refused, as by the command line.
    with pytest.raises(voxsphere.IoError):
        voxsphere.run(phantoms, out, config={"sh.error_degrees": [5, 8], "sh.degree": 8})


def test_run_labels_binary_and_failures(tmp_path):
    nib = pytest.importorskip("nibabel")
    labels = np.zeros((30, 20, 20), np.uint8)
    labels[ellipsoid_mask(labels.shape, (7, 9.5, 9.5), (5, 6, 6))] = 3
    labels[ellipsoid_mask(labels.shape, (21, 9.5, 9.5), (6, 4, 4))] = 7
    path = tmp_path / "two.nii.gz"
    nib.save(nib.Nifti1Image(labels, np.eye(4)), str(path))
    cfg = {"sh.error_degrees": [4], "sh.degree": 4}
    counts = voxsphere.run(path, tmp_path / "a.h5", config=cfg, labels=[7])
    assert counts["done"] == 1 and voxsphere.Store(tmp_path / "a.h5").ids() == ["two_label7"]
    counts = voxsphere.run(path, tmp_path / "b.h5", config=cfg, binary=True)
    assert voxsphere.Store(tmp_path / "b.h5").ids() == ["two"]
    # A label that is not there: a failure record, the command line's exit code 1 (all failed).
    counts = voxsphere.run(path, tmp_path / "c.h5", config=cfg, labels=[5])
    assert counts["failed"] == 1 and counts["exit_code"] == 1
    failed = voxsphere.Store(tmp_path / "c.h5").object("two_label5")
    assert failed.status == "failed" and "empty mask" in failed.reason
    assert failed.vertices.shape == (0, 3)
    with pytest.raises(voxsphere.InvalidInput):
        failed.reconstruct(2)


def test_run_and_store_errors(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(voxsphere.InvalidInput, match="no input images found"):
        voxsphere.run(tmp_path / "empty", tmp_path / "x.h5")
    with pytest.raises(voxsphere.ConfigError, match="labels: '0'"):
        voxsphere.run(tmp_path / "empty", tmp_path / "x.h5", labels=[0])
    with pytest.raises(voxsphere.ConfigError, match="threads"):
        voxsphere.run(tmp_path / "empty", tmp_path / "x.h5", threads=-1)
    with pytest.raises(voxsphere.ConfigError, match="unknown key"):
        voxsphere.run(tmp_path / "empty", tmp_path / "x.h5", config={"no.such": 1})
    with pytest.raises(voxsphere.IoError):
        voxsphere.Store(tmp_path / "missing.h5")
    (tmp_path / "not.h5").write_text("not a store")
    with pytest.raises(voxsphere.IoError):
        voxsphere.Store(tmp_path / "not.h5")
