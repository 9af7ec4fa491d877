"""Calibrated cameras for multi-view video: the pinhole model with OpenCV's distortion, and
readers for the calibration files labs export.

One camera model throughout (``Camera``): intrinsics in pixels, distortion in OpenCV's
order (k1, k2, p1, p2, k3), and the extrinsics as the rigid map world -> camera in
OpenCV's camera frame (x right, y down, z along the optical axis), world units metres.
Projection and undistortion are OpenCV's (``cv2.projectPoints``, ``cv2.undistortPoints``).

Readers:

- Qualisys QTM ``.qca.txt`` (XML; ``read_qca``): per camera a ``transform`` (rotation
  r11..r33 and the camera's position x, y, z in mm) and an ``intrinsic`` (focal lengths and
  principal point in sub-pixel units, radial and tangential distortion). The sub-pixel
  scale is derived per camera from the sensor extent over the image's pixel extent (the
  ``fov_video`` marker) and must agree in u and v. What the rotation means (world to camera
  or the reverse, and how QTM's camera axes sit against OpenCV's) is not written in the
  file, so the reader returns every reading that is a proper rotation; the multi-view step
  keeps the one that puts the scene in front of every camera with the smallest
  reprojection error (``exoadapt.video.multiview``).
- Pose2Sim / Anipose ``Calib.toml`` (``read_toml``): a table per camera with ``name``,
  ``size`` [width, height], ``matrix``, ``distortions`` [k1, k2, p1, p2], ``rotation`` (a
  Rodrigues vector) and ``translation`` (metres), world to camera; the reverse reading is
  returned beside it, to be refused by reprojection.
- OpenCV FileStorage YAML (``read_opencv_yaml``): ``names`` and per camera ``K_<name>``,
  ``dist_<name>``, ``R_<name>`` (Rodrigues) or ``Rot_<name>`` (3 x 3), ``T_<name>`` and
  ``size_<name>`` [width, height] (the intri/extri layout of multi-view toolkits, in one
  file), world to camera; the reverse reading beside it.

A malformed or inconsistent file is an ``InputError`` naming the file and the camera.
"""

from __future__ import annotations

import math
import tomllib
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from exoadapt.errors import InputError

ORTHONORMAL_TOLERANCE = 1e-4
# QTM's camera axes against OpenCV's, up to a proper rotation: the identity and the three
# half turns about one axis.
AXIS_FLIPS = {
    "same axes": (1.0, 1.0, 1.0),
    "y and z flipped": (1.0, -1.0, -1.0),
    "x and z flipped": (-1.0, 1.0, -1.0),
    "x and y flipped": (-1.0, -1.0, 1.0),
}


@dataclass(frozen=True)
class Camera:
    name: str
    width: int  # pixels
    height: int
    matrix: np.ndarray  # (3, 3) intrinsics, pixels
    distortion: np.ndarray  # (5,) k1, k2, p1, p2, k3
    rotation: np.ndarray  # (3, 3) world -> camera
    translation: np.ndarray  # (3,) world -> camera, metres

    def __post_init__(self) -> None:
        for name, value, shape in (
            ("matrix", self.matrix, (3, 3)),
            ("distortion", self.distortion, (5,)),
            ("rotation", self.rotation, (3, 3)),
            ("translation", self.translation, (3,)),
        ):
            array = np.asarray(value, dtype=np.float64)
            if array.shape != shape:
                raise ValueError(f"camera {self.name}: {name} has shape {array.shape}, not {shape}")
            if not np.all(np.isfinite(array)):
                raise ValueError(f"camera {self.name}: {name} is not finite")
            object.__setattr__(self, name, array)
        if self.width < 1 or self.height < 1:
            raise ValueError(f"camera {self.name}: image size {self.width} x {self.height}")
        fx, fy = self.matrix[0, 0], self.matrix[1, 1]
        if not (fx > 0 and fy > 0) or self.matrix[2, 2] != 1.0:
            raise ValueError(f"camera {self.name}: not an intrinsic matrix: {self.matrix.tolist()}")
        off = np.abs(self.rotation @ self.rotation.T - np.eye(3)).max()
        if off > ORTHONORMAL_TOLERANCE or np.linalg.det(self.rotation) < 0:
            raise ValueError(
                f"camera {self.name}: the rotation is not a proper rotation "
                f"(|R R^T - I| = {off:.2g}, det {np.linalg.det(self.rotation):.3f})"
            )

    @property
    def centre(self) -> np.ndarray:
        """The camera's position in the world, metres."""
        return -self.rotation.T @ self.translation

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 3) in this camera's frame."""
        return np.asarray(points, dtype=np.float64) @ self.rotation.T + self.translation

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixels (..., 2) of world points (..., 3), distortion applied (points behind
        the camera project too: check ``to_camera(...)[..., 2]``)."""
        import cv2

        points = np.asarray(points, dtype=np.float64)
        flat = points.reshape(-1, 1, 3)
        if flat.shape[0] == 0:
            return np.zeros((*points.shape[:-1], 2))
        rvec, _ = cv2.Rodrigues(self.rotation)
        pixels, _ = cv2.projectPoints(flat, rvec, self.translation, self.matrix, self.distortion)
        return pixels.reshape(*points.shape[:-1], 2)

    def normalised(self, pixels: np.ndarray) -> np.ndarray:
        """Undistorted normalised image coordinates (..., 2) of pixels (..., 2): the
        points' x / z and y / z in this camera's frame."""
        import cv2

        pixels = np.asarray(pixels, dtype=np.float64)
        flat = pixels.reshape(-1, 1, 2)
        if flat.shape[0] == 0:
            return np.zeros_like(pixels)
        points = cv2.undistortPoints(flat, self.matrix, self.distortion)
        return points.reshape(pixels.shape)

    @property
    def extrinsics(self) -> np.ndarray:
        """The (3, 4) matrix [R | t] of the normalised camera."""
        return np.hstack([self.rotation, self.translation[:, None]])


@dataclass(frozen=True)
class CameraCalibration:
    """The cameras of one calibration file under one reading of its conventions."""

    source: str
    cameras: tuple[Camera, ...]
    interpretation: str = "as the format defines"

    def __post_init__(self) -> None:
        names = [camera.name for camera in self.cameras]
        if not names:
            raise InputError(self.source, "no cameras")
        duplicated = sorted({name for name in names if names.count(name) > 1})
        if duplicated:
            raise InputError(self.source, f"cameras named twice: {duplicated}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(camera.name for camera in self.cameras)

    def subset(self, names: Sequence[str]) -> CameraCalibration:
        """These cameras, in this order (a recording may use fewer views than calibrated)."""
        by_name = {camera.name: camera for camera in self.cameras}
        unknown = [name for name in names if name not in by_name]
        if unknown:
            raise InputError(
                self.source, f"no camera {unknown} in the calibration (it has {list(by_name)})"
            )
        if len(set(names)) != len(names):
            raise InputError(self.source, f"a camera listed twice in {list(names)}")
        return replace(self, cameras=tuple(by_name[name] for name in names))

    def inverted(self) -> CameraCalibration:
        """The reverse reading of every camera's extrinsics (camera -> world taken as
        world -> camera)."""
        cameras = tuple(
            replace(
                camera,
                rotation=camera.rotation.T,
                translation=-camera.rotation.T @ camera.translation,
            )
            for camera in self.cameras
        )
        return replace(self, cameras=cameras, interpretation=f"{self.interpretation}, inverted")


def read_calibration(path: str | Path) -> tuple[CameraCalibration, ...]:
    """Every reading of the calibration file at ``path`` (by its suffix: ``.qca.txt``,
    ``.toml``, ``.yaml`` / ``.yml``), the format's documented one first."""
    path = Path(path)
    name = path.name.lower()
    if not path.is_file():
        raise InputError(path, "no such calibration file")
    if name.endswith(".qca.txt") or name.endswith(".qca"):
        return read_qca(path)
    if name.endswith(".toml"):
        return read_toml(path)
    if name.endswith((".yaml", ".yml")):
        return read_opencv_yaml(path)
    raise InputError(path, "not a calibration this reads (.qca.txt, .toml, .yaml)")


def _number(element: ET.Element, key: str, source: Path, camera: str) -> float:
    value = element.get(key)
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        problem = f"{element.tag} {key} is {value!r}, not a number"
        raise InputError(source, problem, camera) from None
    if not math.isfinite(number):
        raise InputError(source, f"{element.tag} {key} is not finite", camera)
    return number


def _child(element: ET.Element, tag: str, source: Path, camera: str) -> ET.Element:
    found = element.find(tag)
    if found is None:
        raise InputError(source, f"no <{tag}>", camera)
    return found


def read_qca(path: str | Path) -> tuple[CameraCalibration, ...]:
    """Every proper reading of a Qualisys QTM calibration export (see the module doc)."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as error:
        raise InputError(path, f"not readable XML: {error}") from None
    elements = root.findall("./cameras/camera")
    if not elements:
        raise InputError(path, "no <cameras><camera> elements: not a QTM calibration")
    parsed = []
    for index, element in enumerate(elements):
        name = element.get("serial") or f"camera {index + 1}"
        where = f"camera {name}"
        transform = _child(element, "transform", path, where)
        intrinsic = _child(element, "intrinsic", path, where)
        fov = _child(element, "fov_video", path, where)

        def n(e: ET.Element, k: str, where: str = where) -> float:
            return _number(e, k, path, where)

        left, right, top, bottom = (n(fov, k) for k in ("left", "right", "top", "bottom"))
        width, height = round(right - left + 1), round(bottom - top + 1)
        if width < 2 or height < 2:
            raise InputError(path, f"fov_video is {width} x {height} pixels", where)
        # The sub-pixel scale: the sensor's extent over the image's, the same in u and v.
        scale_u = (n(intrinsic, "sensorMaxU") - n(intrinsic, "sensorMinU")) / (right - left)
        scale_v = (n(intrinsic, "sensorMaxV") - n(intrinsic, "sensorMinV")) / (bottom - top)
        if not (scale_u > 0 and abs(scale_u - scale_v) <= 1e-3 * scale_u):
            raise InputError(
                path,
                f"sub-pixel scale {scale_u:.4g} in u but {scale_v:.4g} in v "
                "(sensor extent over fov_video)",
                where,
            )
        fx, fy = n(intrinsic, "focalLengthU") / scale_u, n(intrinsic, "focalLengthV") / scale_v
        cx = n(intrinsic, "centerPointU") / scale_u - left
        cy = n(intrinsic, "centerPointV") / scale_v - top
        skew = n(intrinsic, "skew") / scale_u if intrinsic.get("skew") is not None else 0.0
        matrix = np.array([[fx, skew, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
        distortion = np.array(
            [
                n(intrinsic, "radialDistortion1"),
                n(intrinsic, "radialDistortion2"),
                n(intrinsic, "tangentalDistortion1"),
                n(intrinsic, "tangentalDistortion2"),
                n(intrinsic, "radialDistortion3"),
            ]
        )
        rotation = np.array([[n(transform, f"r{i}{j}") for j in "123"] for i in "123"])
        position = np.array([n(transform, k) for k in "xyz"]) / 1000.0  # mm -> m
        parsed.append((name, width, height, matrix, distortion, rotation, position))
    readings = []
    for transposed in (False, True):
        for label, flips in AXIS_FLIPS.items():
            cameras = []
            for name, width, height, matrix, distortion, rotation, position in parsed:
                world_to_camera = np.diag(flips) @ (rotation.T if transposed else rotation)
                try:
                    cameras.append(
                        Camera(
                            name,
                            width,
                            height,
                            matrix,
                            distortion,
                            world_to_camera,
                            -world_to_camera @ position,
                        )
                    )
                except ValueError as error:
                    raise InputError(path, str(error), f"camera {name}") from None
            meaning = "camera -> world" if transposed else "world -> camera"
            readings.append(CameraCalibration(str(path), tuple(cameras), f"R {meaning}, {label}"))
    return tuple(readings)


def _matrix(value: object, shape: tuple[int, ...], what: str, source: Path, camera: str):
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(source, f"{what} is not numbers", camera) from None
    if array.shape != shape:
        raise InputError(source, f"{what} has shape {array.shape}, not {shape}", camera)
    if not np.all(np.isfinite(array)):
        raise InputError(source, f"{what} is not finite", camera)
    return array


def _distortion(value: object, source: Path, camera: str) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64).ravel()
    if array.size not in (4, 5, 8) or not np.all(np.isfinite(array)):
        raise InputError(source, f"distortion needs 4 or 5 finite values, got {array.size}", camera)
    return np.concatenate([array[:5], np.zeros(5 - min(array.size, 5))])


def _with_inverse(calibration: CameraCalibration) -> tuple[CameraCalibration, ...]:
    return calibration, calibration.inverted()


def _camera(source: Path, name: str, size, matrix, distortion, rotation, translation) -> Camera:
    import cv2

    where = f"camera {name}"
    size = _matrix(size, (2,), "size", source, where)
    matrix = _matrix(matrix, (3, 3), "matrix", source, where)
    rotation = np.asarray(rotation, dtype=np.float64)
    if rotation.size == 3:
        rotation = cv2.Rodrigues(_matrix(rotation.ravel(), (3,), "rotation", source, where))[0]
    rotation = _matrix(rotation, (3, 3), "rotation", source, where)
    translation = _matrix(np.ravel(translation), (3,), "translation", source, where)
    try:
        return Camera(
            name,
            round(size[0]),
            round(size[1]),
            matrix,
            _distortion(distortion, source, where),
            rotation,
            translation,
        )
    except ValueError as error:
        raise InputError(source, str(error), where) from None


def read_toml(path: str | Path) -> tuple[CameraCalibration, ...]:
    """A Pose2Sim / Anipose ``Calib.toml``, and its reverse reading (see the module doc)."""
    path = Path(path)
    try:
        document = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, OSError, UnicodeDecodeError) as error:
        raise InputError(path, f"not readable TOML: {error}") from None
    cameras = []
    for key, table in document.items():
        if key == "metadata" or not isinstance(table, dict):
            continue
        name = str(table.get("name", key))
        missing = [k for k in ("size", "matrix", "distortions", "rotation", "translation")
                   if k not in table]  # fmt: skip
        if missing:
            raise InputError(path, f"no {missing}", f"camera {name}")
        if table.get("fisheye", False):
            raise InputError(path, "a fisheye camera: only the pinhole model is read", name)
        cameras.append(
            _camera(
                path,
                name,
                table["size"],
                table["matrix"],
                table["distortions"],
                table["rotation"],
                table["translation"],
            )
        )
    if not cameras:
        raise InputError(path, "no camera tables")
    return _with_inverse(CameraCalibration(str(path), tuple(cameras)))


def read_opencv_yaml(path: str | Path) -> tuple[CameraCalibration, ...]:
    """An OpenCV FileStorage YAML of several cameras, and its reverse reading."""
    import cv2

    path = Path(path)
    try:
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ | cv2.FILE_STORAGE_FORMAT_YAML)
    except cv2.error as error:
        raise InputError(path, f"not readable OpenCV YAML: {error}") from None
    try:
        if not storage.isOpened():
            raise InputError(path, "not readable OpenCV YAML")
        names_node = storage.getNode("names")
        if names_node.empty() or not names_node.isSeq():
            raise InputError(path, "no list 'names' of the cameras")
        names = [names_node.at(i).string() for i in range(names_node.size())]

        def node(key: str, name: str, required: bool = True):
            found = storage.getNode(f"{key}_{name}")
            if found.empty():
                if required:
                    raise InputError(path, f"no {key}_{name}", f"camera {name}")
                return None
            if found.isSeq():
                return np.array([found.at(i).real() for i in range(found.size())])
            matrix = found.mat()
            if matrix is None:
                raise InputError(path, f"{key}_{name} is not a matrix", f"camera {name}")
            return matrix

        cameras = []
        for name in names:
            rotation = node("Rot", name, required=False)
            if rotation is None:
                rotation = node("R", name)
            cameras.append(
                _camera(
                    path,
                    name,
                    np.ravel(node("size", name)),
                    node("K", name),
                    node("dist", name),
                    rotation,
                    node("T", name),
                )
            )
    finally:
        storage.release()
    return _with_inverse(CameraCalibration(str(path), tuple(cameras)))


def write_toml(calibration: CameraCalibration, path: str | Path) -> None:
    """``calibration`` as a Pose2Sim-style ``Calib.toml`` (world -> camera, Rodrigues)."""
    import cv2

    def numbers(values: np.ndarray) -> str:
        return ", ".join(repr(float(v)) for v in values)

    lines = []
    for camera in calibration.cameras:
        rvec = cv2.Rodrigues(camera.rotation)[0].ravel()
        rows = ", ".join(f"[{numbers(row)}]" for row in camera.matrix)
        # Pose2Sim writes k1, k2, p1, p2; k3 too where it is not zero.
        distortion = camera.distortion[: 5 if camera.distortion[4] else 4]
        lines += [
            f"[{camera.name}]",
            f'name = "{camera.name}"',
            f"size = [{camera.width}, {camera.height}]",
            f"matrix = [{rows}]",
            f"distortions = [{numbers(distortion)}]",
            f"rotation = [{numbers(rvec)}]",
            f"translation = [{numbers(camera.translation)}]",
            "fisheye = false",
            "",
        ]
    Path(path).write_text("\n".join(lines))
