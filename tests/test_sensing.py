import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cosearch import AnalyticDetection, TableDetection, camera_basis, zoom_transform

deg = math.radians


def test_zoom_transform_identity_at_reference():
    theta, delta, l = np.array([0.1, -0.3]), np.array([0.2, 0.05]), np.array([1.0, 3.0])
    t0, d0, l0 = zoom_transform(theta, delta, l, deg(60), deg(45), deg(60), deg(45))
    np.testing.assert_allclose(t0, theta)
    np.testing.assert_allclose(d0, delta)
    np.testing.assert_allclose(l0, l)


def test_zoom_transform_hand_case():
    # w = h = 2 atan(0.5), w0 = h0 = 2 atan(1): l0 = l * 0.5, tan(theta0) = 2 tan(theta)
    w = 2 * math.atan(0.5)
    w0 = math.pi / 2
    t0, d0, l0 = zoom_transform(math.atan(0.2), math.atan(0.1), 4.0, w, w, w0, w0)
    assert l0 == pytest.approx(2.0)
    assert math.tan(t0) == pytest.approx(0.4)
    assert math.tan(d0) == pytest.approx(0.2)


def test_zoom_transform_uses_h_for_delta():
    _, d0, _ = zoom_transform(
        0.0, math.atan(0.1), 1.0, deg(60), 2 * math.atan(0.25), deg(60), 2 * math.atan(0.5)
    )
    assert math.tan(d0) == pytest.approx(0.2)


@settings(max_examples=100, deadline=None)
@given(
    theta=st.floats(-1.2, 1.2),
    delta=st.floats(-1.2, 1.2),
    l=st.floats(0.1, 20.0),
    w=st.floats(0.1, 3.0),
    h=st.floats(0.1, 3.0),
    w0=st.floats(0.1, 3.0),
    h0=st.floats(0.1, 3.0),
)
def test_zoom_transform_preserves_image_area_and_position(theta, delta, l, w, h, w0, h0):
    t0, d0, l0 = zoom_transform(theta, delta, l, w, h, w0, h0)
    # a target of fixed size at depth l covers an image fraction ~ 1 / (l^2 tan(w/2) tan(h/2))
    area = 1 / (l**2 * math.tan(w / 2) * math.tan(h / 2))
    area0 = 1 / (l0**2 * math.tan(w0 / 2) * math.tan(h0 / 2))
    assert area0 == pytest.approx(area, rel=1e-9)
    assert math.tan(t0) / math.tan(w0 / 2) == pytest.approx(math.tan(theta) / math.tan(w / 2))
    assert math.tan(d0) / math.tan(h0 / 2) == pytest.approx(math.tan(delta) / math.tan(h / 2))


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"w": 0.0}, "w"),
        ({"h": math.pi}, "h"),
        ({"w0": -1.0}, "w0"),
        ({"l": -1.0}, "l"),
        ({"theta": float("nan")}, "theta"),
    ],
)
def test_zoom_transform_bad_input(kwargs, name):
    args = {"theta": 0.1, "delta": 0.1, "l": 1.0, "w": 1.0, "h": 1.0, "w0": 1.0, "h0": 1.0}
    args.update(kwargs)
    with pytest.raises(ValueError, match=f"^{name} "):
        zoom_transform(**args)


def test_analytic_detection_formula_and_range():
    b0 = AnalyticDetection(peak=0.8, near=1.0, far=3.0, w0=deg(60), h0=deg(40), border_falloff=0.5)
    assert b0(0.0, 0.0, 2.0) == pytest.approx(0.8)  # on axis, middle of the range
    assert b0(0.0, 0.0, 1.5) == pytest.approx(0.8 * math.sin(math.pi / 4))
    assert b0(0.0, 0.0, 0.99) == 0.0
    assert b0(0.0, 0.0, 3.01) == 0.0
    # at the image border (tan theta = tan(w0/2)), r = 1: the fall-off applies in full
    assert b0(deg(30), 0.0, 2.0) == pytest.approx(0.8 * 0.5)


def test_table_detection_roundtrip_and_interpolation(tmp_path):
    theta = np.linspace(-0.6, 0.6, 5)
    delta = np.linspace(-0.4, 0.4, 3)
    l = np.array([0.5, 1.0, 2.0])
    b0 = np.zeros((5, 3, 3))
    b0[2, 1, :] = [0.2, 0.6, 1.0]
    path = tmp_path / "b0.npz"
    np.savez(path, theta=theta, delta=delta, l=l, b0=b0)
    tab = TableDetection.load(path)
    assert tab.peak == 1.0 and tab.max_range == 2.0
    assert tab(0.0, 0.0, 1.5) == pytest.approx(0.8)
    assert tab(0.0, 0.0, 2.5) == 0.0  # outside the grid


def test_table_detection_bad_files(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        TableDetection.load(tmp_path / "missing.npz")
    bad = tmp_path / "corrupt.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a readable"):
        TableDetection.load(bad)
    part = tmp_path / "part.npz"
    np.savez(part, theta=np.arange(2.0))
    with pytest.raises(ValueError, match="lacks array"):
        TableDetection.load(part)


def test_camera_basis_orientation():
    right, up, fwd = camera_basis(0.0, 0.0)
    np.testing.assert_allclose(fwd, [1, 0, 0])
    np.testing.assert_allclose(up, [0, 0, 1])
    np.testing.assert_allclose(right, [0, -1, 0])
    _, up, fwd = camera_basis(math.pi / 2, deg(30))
    np.testing.assert_allclose(fwd, [0, math.cos(deg(30)), 0.5], atol=1e-12)
    assert up[2] > 0
