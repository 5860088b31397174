"""Point clouds and their readers and writers.

``read_cloud(path, **opts)`` reads PCD, PLY, NumPy, KITTI ``.bin``, ROS 1/2 bags holding
``sensor_msgs/PointCloud2`` and (with ouster-sdk) Ouster pcap/osf; ``write_pcd``/``write_ply``
write clouds back. See ``docs/formats.md``.
"""

from __future__ import annotations

from pivot_nav.cloud.arrays import read_bin, read_npy
from pivot_nav.cloud.bag import read_bag_cloud
from pivot_nav.cloud.errors import (
    CloudFieldError,
    CloudTopicError,
    EmptyCloudFileError,
    OusterUnavailableError,
    TruncatedCloudError,
    UnsupportedCloudFormatError,
)
from pivot_nav.cloud.pcd import read_pcd, write_pcd
from pivot_nav.cloud.ply import read_ply, write_ply
from pivot_nav.cloud.pointcloud import PointCloud
from pivot_nav.cloud.readers import EXTENSIONS, detect_format, read_cloud, read_ouster
from pivot_nav.errors import CloudError

__all__ = [
    "EXTENSIONS",
    "CloudError",
    "CloudFieldError",
    "CloudTopicError",
    "EmptyCloudFileError",
    "OusterUnavailableError",
    "PointCloud",
    "TruncatedCloudError",
    "UnsupportedCloudFormatError",
    "detect_format",
    "read_bag_cloud",
    "read_bin",
    "read_cloud",
    "read_npy",
    "read_ouster",
    "read_pcd",
    "read_ply",
    "write_pcd",
    "write_ply",
]
