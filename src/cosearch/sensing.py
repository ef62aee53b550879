"""The camera and the standard detection function b0 of a recognizer.

A cell centre seen from the camera has camera coordinates (x, y, z), z along the optical
axis; the paper's relative position is theta = arctan(x / z), delta = arctan(y / z), l = z.
"""

from __future__ import annotations

import hashlib
import math
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from cosearch._checks import as_finite, as_nonnegative
from cosearch.scenario import LIMITS

__all__ = [
    "AnalyticDetection",
    "StandardDetection",
    "TableDetection",
    "camera_basis",
    "zoom_transform",
]


def _positive_angle(x: object, name: str) -> np.ndarray:
    arr = as_finite(x, name)
    if np.any(arr <= 0.0) or np.any(arr >= math.pi):
        raise ValueError(f"{name} must be a viewing angle in (0, pi) radians, got {x!r}")
    return arr


def zoom_transform(
    theta: np.ndarray,
    delta: np.ndarray,
    l: np.ndarray,
    w: float,
    h: float,
    w0: float,
    h0: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(theta, delta, l) at viewing angle size <w, h> -> (theta0, delta0, l0) at <w0, h0>.

    The paper's formulas, keeping the image position and the projected area of the target:
    l0 = l sqrt(tan(w/2) tan(h/2) / (tan(w0/2) tan(h0/2))),
    theta0 = arctan(tan(theta) tan(w0/2) / tan(w/2)),
    delta0 = arctan(tan(delta) tan(h0/2) / tan(h/2)) (h, not w, for the vertical angle).
    """
    theta = as_finite(theta, "theta")
    delta = as_finite(delta, "delta")
    l = as_nonnegative(l, "l")
    tw, th = (float(np.tan(_positive_angle(a, n) / 2)) for a, n in ((w, "w"), (h, "h")))
    tw0, th0 = (float(np.tan(_positive_angle(a, n) / 2)) for a, n in ((w0, "w0"), (h0, "h0")))
    if np.any(np.abs(theta) >= math.pi / 2) or np.any(np.abs(delta) >= math.pi / 2):
        raise ValueError("theta and delta must lie in (-pi/2, pi/2)")
    return zoom_transform_tan(np.tan(theta), np.tan(delta), l, tw, th, tw0, th0)


def zoom_transform_tan(
    tan_theta: np.ndarray,
    tan_delta: np.ndarray,
    l: np.ndarray,
    tw: float,
    th: float,
    tw0: float,
    th0: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The zoom transform from tangents (x/z, y/z) and half-angle tangents, unchecked."""
    l0 = l * math.sqrt(tw * th / (tw0 * th0))
    theta0 = np.arctan(tan_theta * (tw0 / tw))
    delta0 = np.arctan(tan_delta * (th0 / th))
    return theta0, delta0, l0


class StandardDetection(Protocol):
    """b0((theta0, delta0, l0)) at the reference viewing angle <w0, h0> of a recognizer."""

    @property
    def peak(self) -> float:
        """The largest b0 value."""

    @property
    def max_range(self) -> float:
        """The farthest depth l0 (metres) at which b0 can be nonzero."""

    @property
    def fingerprint(self) -> str:
        """A text that changes whenever b0 does (part of the look-table cache key)."""

    def __call__(self, theta0: np.ndarray, delta0: np.ndarray, l0: np.ndarray) -> np.ndarray:
        """b0 at the reference-zoom coordinates (theta0, delta0, l0), element-wise."""


@dataclass(frozen=True)
class AnalyticDetection:
    """The analytic default b0 at reference zoom <w0, h0>.

    b0 = peak * sin(pi * (l0 - near) / (far - near)) * (1 - border_falloff * r**2)
    for near <= l0 <= far, and 0 elsewhere, where r = max(|tan theta0| / tan(w0/2),
    |tan delta0| / tan(h0/2)) is the normalised distance from the image centre (1 at the
    border). Zero at the ends of the effective range, ``peak`` at its middle on the axis.
    """

    peak: float
    near: float
    far: float
    w0: float
    h0: float
    border_falloff: float = 0.3

    def __post_init__(self) -> None:
        if not 0.0 < self.peak <= 1.0:
            raise ValueError(f"peak must lie in (0, 1], got {self.peak!r}")
        if not 0.0 <= self.near < self.far:
            raise ValueError(f"need 0 <= near < far, got near={self.near!r}, far={self.far!r}")
        if not 0.0 <= self.border_falloff < 1.0:
            raise ValueError(f"border_falloff must lie in [0, 1), got {self.border_falloff!r}")

    @property
    def max_range(self) -> float:
        """``far``: b0 is 0 beyond it."""
        return self.far

    @property
    def fingerprint(self) -> str:
        """Everything b0 depends on, for the look-table cache key."""
        return repr(self)

    def __call__(self, theta0: np.ndarray, delta0: np.ndarray, l0: np.ndarray) -> np.ndarray:
        """b0 of the analytic model at (theta0, delta0, l0), element-wise."""
        u = (np.asarray(l0) - self.near) / (self.far - self.near)
        radial = np.where((u >= 0.0) & (u <= 1.0), np.sin(np.pi * np.clip(u, 0.0, 1.0)), 0.0)
        r = np.maximum(
            np.abs(np.tan(theta0)) / math.tan(self.w0 / 2),
            np.abs(np.tan(delta0)) / math.tan(self.h0 / 2),
        )
        angular = np.clip(1.0 - self.border_falloff * r * r, 0.0, 1.0)
        return self.peak * radial * angular


class TableDetection:
    """b0 from a lookup table on a (theta, delta, l) grid, trilinear interpolation, 0 outside.

    The .npz holds 1-D increasing arrays ``theta`` and ``delta`` (radians) and ``l`` (metres),
    and ``b0`` of shape (len(theta), len(delta), len(l)) with values in [0, 1].
    """

    def __init__(self, theta: np.ndarray, delta: np.ndarray, l: np.ndarray, b0: np.ndarray):
        axes = []
        for name, ax in (("theta", theta), ("delta", delta), ("l", l)):
            ax = as_finite(ax, name, ndim=1)
            if ax.size < 2 or np.any(np.diff(ax) <= 0):
                raise ValueError(f"{name} grid must be strictly increasing with >= 2 points")
            axes.append(ax)
        b0 = as_finite(b0, "b0", ndim=3)
        if b0.shape != tuple(a.size for a in axes):
            raise ValueError(f"b0 must have shape {tuple(a.size for a in axes)}, got {b0.shape}")
        if b0.min() < 0.0 or b0.max() > 1.0:
            raise ValueError("b0 values must lie in [0, 1]")
        # imported here: scipy.interpolate costs ~0.15 s, and only table recognizers need it
        from scipy.interpolate import RegularGridInterpolator

        self._interp = RegularGridInterpolator(axes, b0, bounds_error=False, fill_value=0.0)
        self.peak = float(b0.max())
        self.max_range = float(axes[2][-1])
        digest = hashlib.sha256()
        for arr in (*axes, b0):
            digest.update(np.ascontiguousarray(arr, dtype=np.float64).tobytes())
        # everything b0 depends on, for the look-table cache key
        self.fingerprint = f"TableDetection({b0.shape}, {digest.hexdigest()})"

    @classmethod
    def load(cls, path: str | Path, max_points: int = LIMITS.table_points) -> TableDetection:
        """Read a table .npz. Each array's declared shape and dtype are checked before its
        data is read (at most ``max_points`` entries, real numbers); nothing is unpickled."""
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"detection table {path} does not exist")
        try:
            with zipfile.ZipFile(path) as archive:
                arrays = {k: _read_member(archive, k, max_points) for k in _TABLE_ARRAYS}
        except (zipfile.BadZipFile, EOFError, OSError, zlib.error) as exc:
            raise ValueError(f"detection table {path} is not a readable .npz: {exc}") from None
        except ValueError as exc:
            raise ValueError(f"detection table {path}: {exc}") from None
        return cls(**arrays)

    def __call__(self, theta0: np.ndarray, delta0: np.ndarray, l0: np.ndarray) -> np.ndarray:
        """b0 interpolated in the table at (theta0, delta0, l0), 0 outside it."""
        pts = np.stack(np.broadcast_arrays(theta0, delta0, l0), axis=-1)
        return self._interp(pts)


_TABLE_ARRAYS = ("theta", "delta", "l", "b0")


def _read_member(archive: zipfile.ZipFile, name: str, max_points: int) -> np.ndarray:
    """One .npy member of an .npz, its header checked before the data is read."""
    try:
        info = archive.getinfo(f"{name}.npy")
    except KeyError:
        raise ValueError(f"lacks array {name!r} (it has {archive.namelist()[:8]})") from None
    with archive.open(info) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = np.lib.format.read_array_header_1_0(f)
        else:
            shape, fortran, dtype = np.lib.format.read_array_header_2_0(f)
        if dtype.kind not in "fiu" or dtype.hasobject:
            raise ValueError(f"array {name!r} must hold real numbers, got dtype {dtype}")
        size = math.prod(shape)
        if size > max_points:
            raise ValueError(
                f"array {name!r} declares shape {shape}: {size:,} entries, at most {max_points:,}"
            )
        # one byte more than declared: reading to the end makes zipfile check the CRC
        data = f.read(size * dtype.itemsize + 1)
        if len(data) != size * dtype.itemsize:
            raise ValueError(f"array {name!r} does not hold the {size:,} entries it declares")
    return np.frombuffer(data, dtype).reshape(shape, order="F" if fortran else "C")


def camera_basis(pan: float, tilt: float) -> np.ndarray:
    """Rows (right, up, forward) of the camera frame in world axes.

    Pan is measured in the floor plane from +x toward +y; tilt is the elevation of the
    optical axis (positive looks up).
    """
    cp, sp, ct, st = math.cos(pan), math.sin(pan), math.cos(tilt), math.sin(tilt)
    forward = np.array([ct * cp, ct * sp, st])
    right = np.array([sp, -cp, 0.0])
    up = np.cross(right, forward)
    return np.stack([right, up, forward])
