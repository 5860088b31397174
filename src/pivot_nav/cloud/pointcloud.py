"""The point-cloud type every part of pivot-nav shares."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pivot_nav.errors import CloudError

__all__ = ["PointCloud"]

FloatArray = NDArray[np.float32]


@dataclass(frozen=True, eq=False)
class PointCloud:
    """A LiDAR point cloud in one frame.

    Attributes:
        xyz: (N, 3) float32 positions (m). Organised clouds keep no-return points as NaN
            so that ``xyz.reshape(H, W, 3)`` is the sensor image; unorganised clouds are
            always finite.
        intensity: optional (N,) float32 return intensity (units of the source).
        ring: optional (N,) int32 ring (laser row) index.
        shape: (H, W) when the cloud is organised (N == H * W, row-major), else None.
        fields: further per-point channels (N,) by name, e.g. ``"material"`` or ``"t"``.
        frame_id: the frame the points are expressed in.
        stamp_ns: acquisition time (ns) when known.
        dropped_nonfinite: how many non-finite points the reader removed.
    """

    xyz: FloatArray
    intensity: FloatArray | None = None
    ring: NDArray[np.int32] | None = None
    shape: tuple[int, int] | None = None
    fields: dict[str, NDArray[Any]] = field(default_factory=dict)
    frame_id: str = "lidar"
    stamp_ns: int | None = None
    dropped_nonfinite: int = 0

    def __post_init__(self) -> None:
        xyz = np.asarray(self.xyz)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise CloudError(f"xyz must have shape (N, 3), got {xyz.shape}")
        if xyz.dtype != np.float32:
            xyz = xyz.astype(np.float32)
        object.__setattr__(self, "xyz", np.ascontiguousarray(xyz))
        n = xyz.shape[0]
        if self.shape is not None:
            h, w = self.shape
            if h * w != n:
                raise CloudError(f"organised shape {self.shape} does not match {n} points")
            object.__setattr__(self, "shape", (int(h), int(w)))
        if self.intensity is not None:
            inten = np.asarray(self.intensity, dtype=np.float32).reshape(-1)
            if inten.shape[0] != n:
                raise CloudError(f"intensity has {inten.shape[0]} values for {n} points")
            object.__setattr__(self, "intensity", inten)
        if self.ring is not None:
            ring = np.asarray(self.ring).reshape(-1).astype(np.int32)
            if ring.shape[0] != n:
                raise CloudError(f"ring has {ring.shape[0]} values for {n} points")
            object.__setattr__(self, "ring", ring)
        for name, values in self.fields.items():
            if np.asarray(values).shape[0] != n:
                raise CloudError(f"field {name!r} has {np.asarray(values).shape[0]} values for {n} points")

    def __len__(self) -> int:
        return int(self.xyz.shape[0])

    @property
    def is_organised(self) -> bool:
        """True when the cloud keeps the sensor's (H, W) layout."""
        return self.shape is not None

    def valid_mask(self) -> NDArray[np.bool_]:
        """Boolean (N,) mask of points with finite coordinates."""
        return np.asarray(np.isfinite(self.xyz).all(axis=1))

    def select(self, mask: NDArray[np.bool_]) -> PointCloud:
        """Return the unorganised sub-cloud of the points where ``mask`` is True."""
        mask = np.asarray(mask, dtype=bool)
        return PointCloud(
            xyz=self.xyz[mask],
            intensity=None if self.intensity is None else self.intensity[mask],
            ring=None if self.ring is None else self.ring[mask],
            shape=None,
            fields={k: np.asarray(v)[mask] for k, v in self.fields.items()},
            frame_id=self.frame_id,
            stamp_ns=self.stamp_ns,
            dropped_nonfinite=self.dropped_nonfinite,
        )

    def finite(self) -> PointCloud:
        """Return the unorganised cloud of finite points (no-returns dropped).

        ``dropped_nonfinite`` keeps counting each non-finite source point once: an organised
        cloud already counts its NaN no-returns, so dropping them adds nothing new.
        """
        mask = self.valid_mask()
        if mask.all() and self.shape is None:
            return self
        out = self.select(mask)
        removed = int((~mask).sum())
        if self.shape is not None:
            count = max(self.dropped_nonfinite, removed)
        else:
            count = self.dropped_nonfinite + removed
        object.__setattr__(out, "dropped_nonfinite", count)
        return out

    def transformed(
        self,
        rotation: NDArray[np.floating[Any]],
        translation: NDArray[np.floating[Any]],
        frame_id: str | None = None,
    ) -> PointCloud:
        """Return the cloud with ``R @ p + t`` applied to every point (layout kept)."""
        r = np.asarray(rotation, dtype=np.float64).reshape(3, 3)
        t = np.asarray(translation, dtype=np.float64).reshape(3)
        xyz = (self.xyz.astype(np.float64) @ r.T + t).astype(np.float32)
        return PointCloud(
            xyz=xyz,
            intensity=self.intensity,
            ring=self.ring,
            shape=self.shape,
            fields=dict(self.fields),
            frame_id=frame_id or self.frame_id,
            stamp_ns=self.stamp_ns,
            dropped_nonfinite=self.dropped_nonfinite,
        )

    @staticmethod
    def from_array(
        points: NDArray[Any], *, shape: tuple[int, int] | None = None, frame_id: str = "lidar"
    ) -> PointCloud:
        """Build a cloud from an (N, 3) or (N, 4) array (4th column: intensity).

        Non-finite points are dropped and counted unless ``shape`` keeps the cloud organised,
        in which case they become NaN no-returns.
        """
        arr = np.asarray(points)
        if arr.ndim != 2 or arr.shape[1] not in (3, 4):
            raise CloudError(f"point array must have shape (N, 3) or (N, 4), got {arr.shape}")
        xyz = arr[:, :3].astype(np.float32)
        inten = arr[:, 3].astype(np.float32) if arr.shape[1] == 4 else None
        return PointCloud.from_columns(xyz, intensity=inten, shape=shape, frame_id=frame_id)

    @staticmethod
    def from_columns(
        xyz: NDArray[Any],
        *,
        intensity: NDArray[Any] | None = None,
        ring: NDArray[Any] | None = None,
        shape: tuple[int, int] | None = None,
        fields: dict[str, NDArray[Any]] | None = None,
        frame_id: str = "lidar",
        stamp_ns: int | None = None,
    ) -> PointCloud:
        """Build a cloud from columns, handling non-finite points by the layout rule.

        Organised (``shape`` given): a point with any non-finite coordinate becomes all-NaN and
        is counted in ``dropped_nonfinite``. Unorganised: such points are removed and counted.
        A non-finite intensity on a finite point is set to 0.
        """
        xyz = np.asarray(xyz, dtype=np.float32).reshape(-1, 3)
        fields = dict(fields or {})
        bad = ~np.isfinite(xyz).all(axis=1)
        n_bad = int(bad.sum())
        inten = None if intensity is None else np.asarray(intensity, dtype=np.float32).reshape(-1).copy()
        if inten is not None:
            inten[~np.isfinite(inten)] = 0.0
        if shape is not None:
            if n_bad:
                xyz = xyz.copy()
                xyz[bad] = np.nan
            return PointCloud(
                xyz=xyz,
                intensity=inten,
                ring=ring,
                shape=shape,
                fields=fields,
                frame_id=frame_id,
                stamp_ns=stamp_ns,
                dropped_nonfinite=n_bad,
            )
        if n_bad:
            keep = ~bad
            xyz = xyz[keep]
            inten = None if inten is None else inten[keep]
            ring = None if ring is None else np.asarray(ring)[keep]
            fields = {k: np.asarray(v)[keep] for k, v in fields.items()}
        return PointCloud(
            xyz=xyz,
            intensity=inten,
            ring=ring,
            shape=None,
            fields=fields,
            frame_id=frame_id,
            stamp_ns=stamp_ns,
            dropped_nonfinite=n_bad,
        )
