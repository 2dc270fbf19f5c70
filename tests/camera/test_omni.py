import numpy as np
import pytest

from robopercept.camera.omni import OmniUnwarper, estimate_ring
from robopercept.core.errors import InvalidInputError
from robopercept.sim.panorama import MirrorModel, PanoramicCamera


def test_unwarp_maps_bearings_to_columns():
    cam = PanoramicCamera(noise_std=0.0)
    mirror = MirrorModel()
    cols = [10, 100, 181, 250, 349]
    pano = np.zeros((cam.height, cam.width, 3), np.uint8)
    pano[:, cols] = 255
    donut = mirror.donut(pano, cam)
    (cu, cv), r_in, r_out = estimate_ring(mirror.donut(np.full_like(pano, 200), cam))
    assert (
        abs(cu - mirror.center[0]) < 0.5
        and abs(r_in - mirror.inner_radius) < 4
        and abs(r_out - mirror.outer_radius) < 2
    )
    un = OmniUnwarper((cu, cv), r_in, r_out, cam.width, cam.height).unwarp(donut)
    profile = un[un.shape[0] // 2, :, 0].astype(float)
    for c in cols:
        win = np.arange(c - 3, c + 4) % cam.width
        peak = np.sum(win * profile[win]) / np.sum(profile[win])
        assert abs(peak - c) <= 0.5, (c, peak)
    np.testing.assert_allclose(
        OmniUnwarper((0, 0), 1, 2).bearings()[180], np.pi - 180.5 * 2 * np.pi / 360
    )
    with pytest.raises(InvalidInputError):
        OmniUnwarper((0, 0), 5, 2)
    with pytest.raises(InvalidInputError, match="ring"):
        estimate_ring(np.zeros((50, 50), np.uint8))
