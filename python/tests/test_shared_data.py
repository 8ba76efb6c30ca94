"""A real object of ../shared/data: voxsphere.parameterize equals a `voxsphere run` of it."""
import numpy as np
import pytest

import voxsphere
from conftest import cli, inspect_json

# JHU ICBM-DTI-81 white-matter labels at 2 mm (91x109x91): label 15 is a small genus-0 object
# (268 voxels; ../shared/data/STATS.tsv).
FILE = "debian-mricron-data/JHU-WhiteMatter-labels-2mm.nii.gz"
LABEL = 15


def test_parameterize_equals_the_command_line_run(binary, shared_data, tmp_path):
    nib = pytest.importorskip("nibabel")
    path = shared_data / FILE
    if not path.is_file():
        pytest.skip(f"{path} is absent")
    store = tmp_path / "jhu.h5"
    cli(binary, "run", path, "--out", store, "--labels", LABEL, "--quiet")
    oid = f"JHU-WhiteMatter-labels-2mm_label{LABEL}"
    stored = voxsphere.Store(store).object(oid)
    assert stored.status == "done"
    img = nib.load(str(path))
    mask = np.asanyarray(img.dataobj)
    # The frame the command line read (ITK, LPS): the qform (whose z axis is the sform's
    # reversed in this file) with x and y negated.
    frame = voxsphere.frame_from_nifti(img)
    np.testing.assert_allclose(frame["spacing"], stored.spacing, rtol=1e-6)
    np.testing.assert_allclose(frame["origin"], stored.origin, atol=1e-4)
    np.testing.assert_allclose(frame["direction"], stored.direction, atol=1e-6)
    r = voxsphere.parameterize(mask, stored.spacing, label=LABEL, origin=stored.origin,
                               direction=stored.direction)
    for name in ("vertices", "triangles", "sphere", "theta", "phi", "coefficients",
                 "normalized_coefficients", "descriptor"):
        assert np.array_equal(getattr(r, name), getattr(stored, name)), name
    assert (r.method, r.method_reason) == (stored.method, stored.method_reason)
    row = inspect_json(binary, store)[oid]
    for key in ("flips", "area_distortion", "area_ratio_min", "area_ratio_max",
                "length_distortion", "vertices", "triangles"):
        assert r.metrics[key] == row[key], key
