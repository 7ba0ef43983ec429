"""The pinhole camera model, in OpenCV's convention, and its PyBullet counterpart.

One :class:`CameraConfig` gives both the OpenGL-style view and projection
matrices that PyBullet renders with (computed here in numpy, identical to
``pybullet.computeViewMatrix`` and ``computeProjectionMatrixFOV``) and the
OpenCV intrinsics ``K`` and extrinsics ``T_cam_world`` (camera x right, y down,
z forward; pixel (0, 0) is the centre of the top-left pixel).

PyBullet's TinyRenderer puts the principal point half a pixel away from the
OpenGL convention (which would be ``cx = W/2 - 0.5``, ``cy = H/2 - 0.5``): it
sits at ``cx = W/2``, ``cy = H/2 - 1``. ``CameraConfig.principal_offset_px``
holds that shift; the sim tests pin it against rendered masks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from kinematics.transforms import invert_transform, transform_points

__all__ = [
    "CameraConfig",
    "PinholeCamera",
    "clamp_window",
    "extrinsics_from_view_matrix",
    "intrinsics_from_projection_matrix",
    "look_at_view_matrix",
    "perspective_projection_matrix",
    "project",
    "projection_matrix_from_intrinsics",
    "unproject_to_plane",
    "window_intrinsics",
]

_GL_TO_CV = np.diag([1.0, -1.0, -1.0, 1.0])
"""OpenGL camera (x right, y up, z back) to OpenCV camera (x right, y down, z forward)."""


def look_at_view_matrix(
    eye_xyz: np.ndarray, target_xyz: np.ndarray, up_xyz: np.ndarray
) -> np.ndarray:
    """OpenGL look-at view matrix, as the 16 column-major floats PyBullet uses.

    Args:
        eye_xyz: camera position, world, metres.
        target_xyz: the point looked at, world, metres.
        up_xyz: the world direction that appears upward in the image.

    Returns:
        ``(16,)`` float64, column-major (``reshape(4, 4, order="F")`` gives the matrix).
    """
    eye = np.asarray(eye_xyz, dtype=float)
    f = np.asarray(target_xyz, dtype=float) - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, np.asarray(up_xyz, dtype=float))
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    M = np.eye(4)
    M[0, :3], M[1, :3], M[2, :3] = s, u, -f
    M[:3, 3] = -M[:3, :3] @ eye
    return M.reshape(16, order="F")


def perspective_projection_matrix(
    fov_deg: float, aspect: float, near: float, far: float
) -> np.ndarray:
    """OpenGL perspective matrix (vertical FOV), as PyBullet's 16 column-major floats."""
    t = 1.0 / math.tan(math.radians(fov_deg) / 2.0)
    M = np.zeros((4, 4))
    M[0, 0] = t / aspect
    M[1, 1] = t
    M[2, 2] = (near + far) / (near - far)
    M[2, 3] = 2.0 * near * far / (near - far)
    M[3, 2] = -1.0
    return M.reshape(16, order="F")


def extrinsics_from_view_matrix(view_matrix: np.ndarray) -> np.ndarray:
    """OpenCV ``T_cam_world`` (4, 4) from a PyBullet/OpenGL column-major view matrix."""
    V = np.asarray(view_matrix, dtype=float).reshape(4, 4, order="F")
    return _GL_TO_CV @ V


def intrinsics_from_projection_matrix(
    projection_matrix: np.ndarray,
    width: int,
    height: int,
    principal_offset_px: tuple[float, float] = (0.5, -0.5),
) -> np.ndarray:
    """OpenCV intrinsics ``K`` (3, 3) from a PyBullet/OpenGL projection matrix.

    Args:
        projection_matrix: 16 column-major floats.
        width: image width, pixels.
        height: image height, pixels.
        principal_offset_px: shift of (cx, cy) from the OpenGL pixel-centre
            convention (W/2 - 0.5, H/2 - 0.5); (0.5, -0.5) for TinyRenderer.
    """
    P = np.asarray(projection_matrix, dtype=float).reshape(4, 4, order="F")
    fx = P[0, 0] * width / 2.0
    fy = P[1, 1] * height / 2.0
    cx = width / 2.0 - 0.5 + principal_offset_px[0] - P[0, 2] * width / 2.0
    cy = height / 2.0 - 0.5 + principal_offset_px[1] + P[1, 2] * height / 2.0
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def projection_matrix_from_intrinsics(
    K: np.ndarray,
    width: int,
    height: int,
    near: float,
    far: float,
    principal_offset_px: tuple[float, float] = (0.5, -0.5),
) -> np.ndarray:
    """OpenGL projection matrix (16 column-major floats) whose image has intrinsics ``K``.

    The inverse of :func:`intrinsics_from_projection_matrix`: a general (possibly
    off-centre, asymmetric) frustum, as ``glFrustum`` builds, whose ``P[0, 2]`` and
    ``P[1, 2]`` move the principal point away from the image centre.

    Args:
        K: ``(3, 3)`` OpenCV intrinsics (zero skew), pixels.
        width: image width, pixels.
        height: image height, pixels.
        near: near clipping plane, metres.
        far: far clipping plane, metres.
        principal_offset_px: the renderer's shift of (cx, cy) from the OpenGL
            pixel-centre convention; (0.5, -0.5) for TinyRenderer.
    """
    K = np.asarray(K, dtype=float)
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    M = np.zeros((4, 4))
    M[0, 0] = 2.0 * fx / width
    M[1, 1] = 2.0 * fy / height
    M[0, 2] = (width / 2.0 - 0.5 + principal_offset_px[0] - cx) * 2.0 / width
    M[1, 2] = (cy - height / 2.0 + 0.5 - principal_offset_px[1]) * 2.0 / height
    M[2, 2] = (near + far) / (near - far)
    M[2, 3] = 2.0 * near * far / (near - far)
    M[3, 2] = -1.0
    return M.reshape(16, order="F")


def window_intrinsics(K: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    """Intrinsics ``(3, 3)`` (or ``(N, 3, 3)``) of a window ``box = (u0, v0, w, h)`` of an image.

    A window (a crop, or a render of only that part of the frame) is a pinhole
    camera with the same pose and focal lengths and the principal point moved by
    the window's origin: ``cx - u0``, ``cy - v0``. Pixel ``(u, v)`` of the window is
    pixel ``(u + u0, v + v0)`` of the full image. ``K`` may be batched ``(N, 3, 3)``
    with ``box`` an ``(N, 4)`` array.
    """
    Kw = np.array(K, dtype=float)
    b = np.asarray(box, dtype=float)
    Kw[..., 0, 2] -= b[..., 0]
    Kw[..., 1, 2] -= b[..., 1]
    return Kw


def clamp_window(
    centre_uv_px: np.ndarray, size_px: tuple[int, int], image_size: tuple[int, int]
) -> tuple[int, int, int, int]:
    """The window ``(u0, v0, w, h)`` of ``size_px = (w, h)`` nearest to centred on a pixel,
    shifted (never shrunk) to lie inside an image of ``image_size = (width, height)``.

    Every pixel of the window is a pixel of the image (as a real sensor's region of
    interest must be), and its size is always ``size_px`` (what a network traced for
    one shape needs); near the image's border the point is off the window's centre.

    Raises:
        ValueError: the window is larger than the image.
    """
    (w, h), (W, H) = (int(s) for s in size_px), (int(s) for s in image_size)
    if not (0 < w <= W and 0 < h <= H):
        raise ValueError(f"window {w}x{h} does not fit an image of {W}x{H} pixels")
    u, v = (float(c) for c in np.asarray(centre_uv_px, dtype=float))
    if not (math.isfinite(u) and math.isfinite(v)):
        raise ValueError(f"window centre {centre_uv_px} is not finite")
    # the pixel holding (u, v) (pixel (0, 0) is the centre of the top-left pixel) goes to the
    # window's pixel (w // 2, h // 2)
    u0 = min(max(math.floor(u + 0.5) - w // 2, 0), W - w)
    v0 = min(max(math.floor(v + 0.5) - h // 2, 0), H - h)
    return u0, v0, w, h


def project(xyz_world: np.ndarray, K: np.ndarray, T_cam_world: np.ndarray) -> np.ndarray:
    """Project world points ``(..., 3)`` to pixels ``(..., 2)`` as (u right, v down).

    ``K`` may be ``(3, 3)`` or batched ``(..., 3, 3)``, likewise ``T_cam_world``.
    """
    p_cam = transform_points(T_cam_world, xyz_world)
    uvw = np.einsum("...ij,...j->...i", np.asarray(K, dtype=float), p_cam)
    return uvw[..., :2] / uvw[..., 2:3]


def unproject_to_plane(
    uv_px: np.ndarray, z_world: np.ndarray | float, K: np.ndarray, T_cam_world: np.ndarray
) -> np.ndarray:
    """Intersect the camera rays through pixels ``(..., 2)`` with planes ``z = z_world``.

    Returns ``(..., 3)`` world points, metres. Rays parallel to the plane give
    non-finite values; a top-down camera never produces them.
    """
    uv = np.asarray(uv_px, dtype=float)
    K = np.asarray(K, dtype=float)
    ones = np.ones(uv.shape[:-1] + (1,))
    d_cam = np.einsum("...ij,...j->...i", np.linalg.inv(K), np.concatenate([uv, ones], -1))
    T_world_cam = invert_transform(T_cam_world)
    R = T_world_cam[..., :3, :3]
    origin = T_world_cam[..., :3, 3]
    d_world = np.einsum("...ij,...j->...i", R, d_cam)
    t = (np.asarray(z_world, dtype=float) - origin[..., 2]) / d_world[..., 2]
    return origin + t[..., None] * d_world


@dataclass(frozen=True)
class PinholeCamera:
    """A calibrated camera: intrinsics ``K`` (3, 3), extrinsics ``T_cam_world`` (4, 4), size.

    Two families of methods. :meth:`project` and :meth:`unproject_to_plane` are this
    module's function forms (they broadcast over points; datagen's ground truth uses
    them). :meth:`project_cached`, :meth:`unproject` and :meth:`depth` use matrices
    computed once per camera (:attr:`K_inv`, :attr:`R_world_cam`, :attr:`position_world`),
    for code that calls them many times per frame (vision's geometry). The two agree to
    rounding (about 1e-15 relative), not to the last bit: their sums run in another order.
    Treat ``K`` and ``T_cam_world`` as read-only: the cached matrices are not recomputed.

    Attributes:
        K: ``(3, 3)`` float64 intrinsics, pixels.
        T_cam_world: ``(4, 4)`` float64 rigid transform, world -> camera, metres.
        width: image width, pixels (None where not known).
        height: image height, pixels (None where not known).
    """

    K: np.ndarray
    T_cam_world: np.ndarray
    width: int | None = None
    height: int | None = None

    def __post_init__(self) -> None:
        # float64 arrays (a no-op for float64 input); the cached matrices are derived from them
        object.__setattr__(self, "K", np.asarray(self.K, dtype=float))
        object.__setattr__(self, "T_cam_world", np.asarray(self.T_cam_world, dtype=float))

    @cached_property
    def K_inv(self) -> np.ndarray:
        """Inverse intrinsics ``(3, 3)``: pixel ``(u, v, 1)`` -> camera ray direction."""
        return _read_only(np.linalg.inv(self.K))

    @cached_property
    def R_world_cam(self) -> np.ndarray:
        """Rotation ``(3, 3)`` camera -> world (the transpose of ``T_cam_world``'s)."""
        return _read_only(self.T_cam_world[:3, :3].T)

    @cached_property
    def position_world(self) -> np.ndarray:
        """Camera centre (the rays' origin) in the world frame, ``(3,)`` metres."""
        return _read_only(-self.R_world_cam @ self.T_cam_world[:3, 3])

    def project(self, xyz_world: np.ndarray) -> np.ndarray:
        """World points ``(..., 3)`` metres -> pixels ``(..., 2)``; :func:`project`."""
        return project(xyz_world, self.K, self.T_cam_world)

    def unproject_to_plane(self, uv_px: np.ndarray, z_world: np.ndarray | float) -> np.ndarray:
        """Pixels ``(..., 2)`` -> world points ``(..., 3)`` on ``z = z_world``; :func:`unproject_to_plane`."""
        return unproject_to_plane(uv_px, z_world, self.K, self.T_cam_world)

    def project_cached(self, xyz_world: np.ndarray) -> np.ndarray:
        """World points ``(..., 3)`` metres -> pixels ``(..., 2)``, as (u right, v down).

        The cached-matrix form of :meth:`project` (equal to rounding).
        """
        T = self.T_cam_world
        p_cam = np.asarray(xyz_world, dtype=float) @ self.R_world_cam + T[:3, 3]
        uvw = p_cam @ self.K.T
        return uvw[..., :2] / uvw[..., 2:3]

    def unproject(self, uv_px: np.ndarray, z_world: float) -> np.ndarray:
        """One pixel ``(2,)`` -> the world point ``(3,)``, metres, on the plane ``z = z_world``.

        The cached-matrix form of :meth:`unproject_to_plane` for a single pixel
        (equal to rounding); a ray parallel to the plane gives non-finite values.
        """
        d = self.R_world_cam @ (self.K_inv @ np.array([uv_px[0], uv_px[1], 1.0]))
        origin = self.position_world
        return origin + ((z_world - origin[2]) / d[2]) * d

    def depth(self, xyz_world: np.ndarray) -> float:
        """Distance of one world point ``(3,)`` along the optical axis (camera z), metres."""
        T = self.T_cam_world
        return float(T[2, :3] @ xyz_world + T[2, 3])


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


class _CachedMatrix:
    """A read-only attribute of :class:`CameraConfig`: a copy of one of its cached matrices
    (so that no caller can change the cached one).

    Args:
        index: the matrix's place in ``CameraConfig._matrices``.
        doc: what the matrix is, with its shape.
    """

    def __init__(self, index: int, doc: str) -> None:
        self.index = index
        self.__doc__ = doc

    def __get__(self, cam: CameraConfig | None, owner: type | None = None) -> np.ndarray:
        if cam is None:  # looked up on the class (help, docs): the descriptor itself
            return self  # type: ignore[return-value]
        return cam._matrices[self.index].copy()


@dataclass(frozen=True)
class CameraConfig:
    """The top-down camera: pose, field of view and image size.

    The default frames the strike region (x 0.55-0.85 m, |y| <= 0.15 m), the
    table's far edge and the bucket; image up is world +x (towards the bucket).
    """

    eye_xyz: tuple[float, float, float] = (0.79, 0.0, 1.0)
    """Camera position, world, metres."""
    target_xyz: tuple[float, float, float] = (0.79, 0.0, 0.0)
    """Point the optical axis passes through, world, metres."""
    up_xyz: tuple[float, float, float] = (1.0, 0.0, 0.0)
    """World direction shown as image up."""
    fov_deg: float = 31.0
    """Vertical field of view, degrees."""
    width: int = 128
    """Image width, pixels."""
    height: int = 128
    """Image height, pixels."""
    near: float = 0.1
    """Near clipping plane, metres."""
    far: float = 3.0
    """Far clipping plane, metres."""
    principal_offset_px: tuple[float, float] = (0.5, -0.5)
    """TinyRenderer's shift of (cx, cy) from the OpenGL pixel-centre convention."""

    @property
    def aspect(self) -> float:
        """Width over height."""
        return self.width / self.height

    @cached_property
    def _matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        # computed once per config (the renderer asks for them every frame); the properties
        # hand out copies, so no caller can change the cached ones
        view = look_at_view_matrix(self.eye_xyz, self.target_xyz, self.up_xyz)
        proj = perspective_projection_matrix(self.fov_deg, self.aspect, self.near, self.far)
        K = intrinsics_from_projection_matrix(proj, self.width, self.height, self.principal_offset_px)
        return view, proj, K, extrinsics_from_view_matrix(view)

    view_matrix = _CachedMatrix(0, "PyBullet view matrix, 16 column-major floats.")
    projection_matrix = _CachedMatrix(1, "PyBullet projection matrix, 16 column-major floats.")
    K = _CachedMatrix(2, "OpenCV intrinsics (3, 3) for the renderer actually used.")
    T_cam_world = _CachedMatrix(3, "OpenCV extrinsics (4, 4): world -> camera.")

    @property
    def camera(self) -> PinholeCamera:
        """The calibrated :class:`PinholeCamera` of this config."""
        return PinholeCamera(self.K, self.T_cam_world, self.width, self.height)

    def depth_from_buffer(self, depth_buffer: np.ndarray) -> np.ndarray:
        """Convert PyBullet's non-linear depth buffer in [0, 1] to metres along the optical axis."""
        d = np.asarray(depth_buffer, dtype=np.float64)
        return self.far * self.near / (self.far - (self.far - self.near) * d)
