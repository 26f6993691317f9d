"""Type stubs of sherd's native module (see the docstrings for the details)."""

import os
from typing import Any, Callable, Dict, List, Literal, Optional, Sequence, Tuple, Union, overload

import numpy as np
import numpy.typing as npt

__version__: str

PathLike = Union[str, os.PathLike]
ArrayLike = npt.ArrayLike
MeshLike = Union[PathLike, Tuple[ArrayLike, ArrayLike], Tuple[ArrayLike, ArrayLike, ArrayLike]]

class SherdError(Exception):
    """Base class of every error raised by sherd."""

class SherdFileNotFoundError(SherdError, FileNotFoundError):
    """An input file or folder does not exist."""

class SherdOSError(SherdError, OSError):
    """An I/O error: an input that cannot be read, an output that cannot be written."""

class SherdValueError(SherdError, ValueError):
    """A malformed file, an invalid option, or an array of the wrong shape."""

class SherdTypeError(SherdError, TypeError):
    """An argument of the wrong type or dtype."""

class SherdMemoryError(SherdError, MemoryError):
    """A size over sherd's size guard."""

# --- hyperspectral -------------------------------------------------------------------------

def read_envi(
    path: PathLike,
    *,
    dtype: Literal["float32", "float64", "native"] = "float32",
    byte_order: Optional[Literal["little", "big"]] = None,
) -> Tuple[np.ndarray, Dict[str, Any]]:
    """Reads an ENVI cube (or a Specim IQ capture folder): ``(cube (lines, samples, bands), header)``."""

@overload
def cluster_hsi(
    cube: Union[ArrayLike, PathLike],
    mask: Union[None, ArrayLike, PathLike] = None,
    recipe: Literal["default", "reference"] = "default",
    *,
    header: Optional[Dict[str, Any]] = None,
    bbl: Optional[Sequence[float]] = None,
    ignore_value: Optional[float] = None,
    byte_order: Optional[Literal["little", "big"]] = None,
    angle: Optional[int] = None,
    auto_mask: bool = False,
    pca_variance: Optional[float] = None,
    smooth: Optional[float] = None,
    hdbscan_mst: Optional[Literal["auto", "prim", "boruvka"]] = None,
    threads: Optional[int] = None,
    return_info: Literal[False] = False,
) -> npt.NDArray[np.int32]: ...
@overload
def cluster_hsi(
    cube: Union[ArrayLike, PathLike],
    mask: Union[None, ArrayLike, PathLike] = None,
    recipe: Literal["default", "reference"] = "default",
    *,
    header: Optional[Dict[str, Any]] = None,
    bbl: Optional[Sequence[float]] = None,
    ignore_value: Optional[float] = None,
    byte_order: Optional[Literal["little", "big"]] = None,
    angle: Optional[int] = None,
    auto_mask: bool = False,
    pca_variance: Optional[float] = None,
    smooth: Optional[float] = None,
    hdbscan_mst: Optional[Literal["auto", "prim", "boruvka"]] = None,
    threads: Optional[int] = None,
    return_info: Literal[True],
) -> Tuple[npt.NDArray[np.int32], Dict[str, Any]]: ...
def hdbscan(
    X: ArrayLike,
    min_cluster_size: int = 5,
    min_samples: Optional[int] = None,
    cluster_selection_epsilon: float = 0.0,
    allow_single_cluster: bool = False,
    *,
    cluster_selection_method: Literal["eom", "leaf"] = "eom",
    metric: Literal["euclidean"] = "euclidean",
    alpha: float = 1.0,
    algorithm: Literal["best", "prims_kdtree", "boruvka_kdtree"] = "best",
    approx_min_span_tree: bool = True,
    core_dist_n_jobs: Optional[int] = None,
    leaf_size: Optional[int] = None,
    max_cluster_size: int = 0,
    threads: Optional[int] = None,
) -> npt.NDArray[np.int64]:
    """HDBSCAN labels with the Python ``hdbscan`` package's semantics (-1 noise)."""

# --- COLMAP models -------------------------------------------------------------------------

class Camera:
    """A camera: COLMAP model name, image size and parameters in COLMAP order."""

    def __init__(
        self,
        model: str,
        width: int,
        height: int,
        params: ArrayLike,
        camera_id: Optional[int] = None,
    ) -> None: ...
    @property
    def camera_id(self) -> Optional[int]: ...
    @property
    def model(self) -> str: ...
    @property
    def width(self) -> int: ...
    @property
    def height(self) -> int: ...
    @property
    def params(self) -> npt.NDArray[np.float64]: ...
    @property
    def params_info(self) -> str: ...
    def calibration_matrix(self) -> npt.NDArray[np.float64]: ...

class Image:
    """An image of a reconstruction: name, camera, pose and 2D points."""

    @property
    def image_id(self) -> int: ...
    @property
    def name(self) -> str: ...
    @property
    def camera_id(self) -> int: ...
    @property
    def registered(self) -> bool: ...
    @property
    def cam_from_world(self) -> npt.NDArray[np.float64]: ...
    @property
    def rotation_wxyz(self) -> Tuple[float, float, float, float]: ...
    @property
    def translation(self) -> Tuple[float, float, float]: ...
    def projection_center(self) -> Tuple[float, float, float]: ...
    @property
    def points2D_xy(self) -> npt.NDArray[np.float64]: ...
    @property
    def point3D_ids(self) -> npt.NDArray[np.int64]: ...
    @property
    def num_points2D(self) -> int: ...
    @property
    def num_points3D(self) -> int: ...

class Point3D:
    """A triangulated 3D point."""

    @property
    def point3D_id(self) -> int: ...
    @property
    def xyz(self) -> Tuple[float, float, float]: ...
    @property
    def color(self) -> Tuple[int, int, int]: ...
    @property
    def error(self) -> float: ...
    @property
    def track(self) -> npt.NDArray[np.int64]: ...

class Reconstruction:
    """A COLMAP reconstruction (read-only from Python)."""

    def __init__(self, path: PathLike) -> None: ...
    @staticmethod
    def read(path: PathLike) -> "Reconstruction": ...
    def write(self, path: PathLike, binary: bool = True) -> None: ...
    def write_text(self, path: PathLike) -> None: ...
    def write_binary(self, path: PathLike) -> None: ...
    @property
    def cameras(self) -> Dict[int, Camera]: ...
    @property
    def images(self) -> Dict[int, Image]: ...
    @property
    def points3D(self) -> Dict[int, Point3D]: ...
    @property
    def point3D_ids(self) -> npt.NDArray[np.uint64]: ...
    @property
    def xyz(self) -> npt.NDArray[np.float64]: ...
    @property
    def color(self) -> npt.NDArray[np.uint8]: ...
    @property
    def error(self) -> npt.NDArray[np.float64]: ...
    @property
    def tracks(self) -> List[npt.NDArray[np.int64]]: ...
    @property
    def num_cameras(self) -> int: ...
    @property
    def num_images(self) -> int: ...
    def num_reg_images(self) -> int: ...
    @property
    def num_points3D(self) -> int: ...
    def find_image_with_name(self, name: str) -> Optional[Image]: ...
    def camera_of(self, image: Union[Image, int]) -> Camera: ...
    def summary(self) -> Dict[str, Any]: ...
    def compare(
        self, other: "Reconstruction", robust: bool = False, inlier_threshold: float = 0.01
    ) -> Dict[str, Any]: ...

def read_model(path: PathLike) -> Reconstruction:
    """Reads a COLMAP model (text or binary) or a ground-truth set."""

# --- ray casting ---------------------------------------------------------------------------

class RayCaster:
    """A BVH over a triangle mesh."""

    def __init__(self, mesh: MeshLike) -> None: ...
    @property
    def num_faces(self) -> int: ...
    def cast(
        self,
        camera: Camera,
        cam_from_world: Union[ArrayLike, Image],
        *,
        scale: float = 1.0,
        normal_frame: Literal["world", "camera"] = "world",
        normal_kind: Literal["shading", "face"] = "shading",
        threads: Optional[int] = None,
    ) -> Tuple[npt.NDArray[np.float32], npt.NDArray[np.int32], npt.NDArray[np.float32]]: ...

def raycast(
    mesh: MeshLike,
    camera: Camera,
    cam_from_world: Union[ArrayLike, Image],
    *,
    scale: float = 1.0,
    normal_frame: Literal["world", "camera"] = "world",
    normal_kind: Literal["shading", "face"] = "shading",
    threads: Optional[int] = None,
) -> Tuple[npt.NDArray[np.float32], npt.NDArray[np.int32], npt.NDArray[np.float32]]:
    """``(depth (h, w), face_ids (h, w), normals (h, w, 3))`` of a mesh seen by a camera."""

def read_mesh(path: PathLike) -> Dict[str, np.ndarray]:
    """Reads a mesh file as arrays (vertices, faces, and normals/colors/uvs where present)."""

# --- targets -------------------------------------------------------------------------------

def select_targets(
    mesh: MeshLike,
    *,
    units_per_cm: float,
    model: Union[None, Reconstruction, PathLike] = None,
    image: Optional[str] = None,
    camera_json: Optional[PathLike] = None,
    camera: Optional[Camera] = None,
    cam_from_world: Union[None, ArrayLike, Image] = None,
    labels: Union[None, ArrayLike, PathLike] = None,
    datacube_angle: int = 0,
    register: bool = False,
    hsi_focal_px: Optional[float] = None,
    robot_from_model: Union[None, PathLike, Dict[str, Any]] = None,
    standoff_cm: float = 2.0,
    artifact: Optional[str] = None,
    graded_rim: bool = False,
    reference_rules: bool = False,
    mesh_name: Optional[str] = None,
    threads: Optional[int] = None,
) -> Dict[str, Any]:
    """pXRF and Raman targets: ``{"xrf_report", "raman_report", "hsi_camera"}`` as the CLI's JSON."""

# Photos to models: the sparse chain and the dense stages (options: sherd.toml sections as a
# dict, or the path of a sherd.toml; progress: called as progress(stage, step, done, total)).
Options = Union[Dict[str, Dict[str, Any]], PathLike, None]
Progress = Optional[Callable[[str, str, int, int], Any]]

def extract_features(
    image: Union[PathLike, np.ndarray], *, max_image_size: int = 3200, max_num_features: int = 8192
) -> Tuple[np.ndarray, np.ndarray]:
    """SIFT keypoints (N, 4) float32 ``x, y, scale, orientation`` and descriptors (N, 128) uint8."""

def match(
    descriptors1: np.ndarray,
    descriptors2: np.ndarray,
    *,
    max_ratio: float = 0.8,
    max_distance: float = 0.7,
    cross_check: bool = True,
) -> np.ndarray:
    """Matches (M, 2) uint32: index in descriptors1, index in descriptors2."""

def reconstruct(
    images_dir: PathLike,
    *,
    options: Options = None,
    output: Optional[PathLike] = None,
    threads: Optional[int] = None,
    progress: Progress = None,
) -> Reconstruction:
    """Photos of a folder to a reconstruction, as ``sherd run``'s sparse stage."""

def densify(
    model: PathLike,
    images_dir: PathLike,
    *,
    output: Optional[PathLike] = None,
    masks: Optional[PathLike] = None,
    options: Options = None,
    threads: Optional[int] = None,
    progress: Progress = None,
) -> Dict[str, np.ndarray]:
    """An undistorted model to a fused cloud: ``xyz``, ``normals``, ``colors``."""

def mesh(
    cloud: PathLike,
    *,
    output: Optional[PathLike] = None,
    model: Optional[PathLike] = None,
    options: Options = None,
    threads: Optional[int] = None,
) -> Dict[str, np.ndarray]:
    """A cloud (PLY) to a mesh: ``xyz``, ``normals``, ``faces``."""

def texture(
    mesh: PathLike,
    model: PathLike,
    images_dir: PathLike,
    output: PathLike,
    *,
    options: Options = None,
    threads: Optional[int] = None,
) -> Dict[str, Any]:
    """Textures a mesh into ``output`` (.glb or .obj); returns the texturing's facts."""

def run(
    artefact: PathLike,
    out: PathLike,
    *,
    options: Options = None,
    threads: Optional[int] = None,
    progress: Progress = None,
) -> Dict[str, Any]:
    """The whole pipeline (``sherd run ARTEFACT -o OUT``); returns its JSON summary."""
