"""sherd: photogrammetry and hyperspectral toolkit for archaeological artefacts.

The Python bindings of the sherd Rust libraries:

- hyperspectral cubes: :func:`read_envi`, :func:`cluster_hsi` (``sherd hsi cluster``),
  :func:`hdbscan` and :class:`HDBSCAN` (the Python ``hdbscan`` package's semantics);
- COLMAP models: :class:`Reconstruction` (read, write, compare), :class:`Camera`,
  :class:`Image`, :class:`Point3D`, :func:`read_model`;
- ray casting: :class:`RayCaster`, :func:`raycast`, :func:`read_mesh`;
- pXRF and Raman targets: :func:`select_targets` (``sherd targets``);
- photos to models: :func:`extract_features`, :func:`match`, :func:`reconstruct` (``sherd
  sparse``), :func:`densify`, :func:`mesh`, :func:`texture` and :func:`run` (``sherd run``),
  with progress callbacks; Ctrl-C stops them with ``KeyboardInterrupt``.

Every error derives from :class:`SherdError` and carries sherd's message, which names the file
or argument and the problem; missing files are also ``FileNotFoundError``, bad values and
shapes ``ValueError``, wrong types ``TypeError``, sizes over sherd's size guard
``MemoryError``. Long calls release the GIL.
"""

from __future__ import annotations

from typing import Any, Optional

from ._sherd import (
    Camera,
    Image,
    Point3D,
    RayCaster,
    Reconstruction,
    SherdError,
    SherdFileNotFoundError,
    SherdMemoryError,
    SherdOSError,
    SherdTypeError,
    SherdValueError,
    __version__,
    cluster_hsi,
    densify,
    extract_features,
    hdbscan,
    match,
    mesh,
    raycast,
    read_envi,
    read_mesh,
    read_model,
    reconstruct,
    run,
    select_targets,
    texture,
)


class HDBSCAN:
    """A stand-in for ``hdbscan.HDBSCAN`` with the options :func:`hdbscan` implements.

    ``HDBSCAN(min_cluster_size=15).fit_predict(X)`` gives the labels of
    :func:`hdbscan`; after :meth:`fit`, ``labels_`` holds them. Keyword arguments are those of
    :func:`hdbscan` (an unsupported option raises ``TypeError`` or ``SherdValueError``).
    """

    def __init__(self, min_cluster_size: int = 5, **options: Any) -> None:
        self.min_cluster_size = min_cluster_size
        self.options = dict(options)
        self.labels_: Optional[Any] = None

    def fit(self, X: Any, y: Any = None) -> "HDBSCAN":
        """Clusters ``X`` (``(n_samples, n_features)``); the labels go to ``labels_``."""
        self.labels_ = hdbscan(X, min_cluster_size=self.min_cluster_size, **self.options)
        return self

    def fit_predict(self, X: Any, y: Any = None) -> Any:
        """Clusters ``X`` and returns the int64 labels (``-1`` noise)."""
        return self.fit(X).labels_

    def __repr__(self) -> str:
        opts = "".join(f", {k}={v!r}" for k, v in self.options.items())
        return f"HDBSCAN(min_cluster_size={self.min_cluster_size}{opts})"


__all__ = [
    "__version__",
    "SherdError",
    "SherdFileNotFoundError",
    "SherdOSError",
    "SherdValueError",
    "SherdTypeError",
    "SherdMemoryError",
    "read_envi",
    "cluster_hsi",
    "hdbscan",
    "HDBSCAN",
    "Camera",
    "Image",
    "Point3D",
    "Reconstruction",
    "read_model",
    "RayCaster",
    "raycast",
    "read_mesh",
    "select_targets",
    "extract_features",
    "match",
    "reconstruct",
    "densify",
    "mesh",
    "texture",
    "run",
]
