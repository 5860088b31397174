"""Message conversion of the ROS part (rclpy message classes, no DDS) and the extra's absence."""

from __future__ import annotations

import importlib.util
import math
import subprocess
import sys

import numpy as np
import pytest

from pivot_nav.cloud import PointCloud
from pivot_nav.costmap import Costmap
from pivot_nav.errors import CloudError

REPO_SRC = str(__import__("pathlib").Path(__file__).resolve().parents[2] / "src")


def _no_rclpy(code: str) -> subprocess.CompletedProcess[str]:
    prog = "import sys; sys.modules['rclpy'] = None\n" + code
    return subprocess.run(
        [sys.executable, "-c", prog],
        capture_output=True,
        text=True,
        env={"PYTHONPATH": REPO_SRC, "PATH": ""},
        timeout=60,
    )


def test_without_rclpy_import_is_a_typed_error_naming_the_extra() -> None:
    r = _no_rclpy(
        "try:\n    import pivot_nav.ros\nexcept ImportError as exc:\n"
        "    from pivot_nav.errors import PivotError\n"
        "    print(type(exc).__name__, isinstance(exc, PivotError), exc)\n"
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("RosUnavailableError True")
    assert "pip install 'pivot-nav[ros]'" in r.stdout


@pytest.mark.parametrize("cmd", ["run", "teach --path-csv t.csv", "sim"])
def test_without_rclpy_pivot_ros_exits_2_with_the_install_hint(cmd: str) -> None:
    r = _no_rclpy(
        f"sys.argv = ['pivot', 'ros', *{cmd.split()!r}]\nfrom pivot_nav.cli.main import main\nmain()"
    )
    assert r.returncode == 2, r.stdout + r.stderr
    assert "pivot-nav[ros]" in r.stdout + r.stderr


def test_nothing_outside_pivot_nav_ros_imports_rclpy() -> None:
    from pathlib import Path

    src = Path(REPO_SRC) / "pivot_nav"
    offenders = [
        str(p.relative_to(src))
        for p in src.rglob("*.py")
        if "ros" not in p.relative_to(src).parts[:1]
        and any(
            line.strip().startswith(
                ("import rclpy", "from rclpy", "from sensor_msgs", "from nav_msgs", "from std_srvs")
            )
            for line in p.read_text(encoding="utf-8").splitlines()
        )
    ]
    assert offenders == []


# The conversions below need the message classes of the optional ros extra.
needs_ros = pytest.mark.skipif(importlib.util.find_spec("rclpy") is None, reason="needs pivot-nav[ros]")


def _cloud(rng: np.random.Generator, organised: bool) -> PointCloud:
    xyz = rng.normal(0, 5, (8 * 16, 3)).astype(np.float32)
    if organised:
        xyz[3] = np.nan
    return PointCloud.from_columns(
        xyz,
        intensity=rng.uniform(0, 255, 128).astype(np.float32),
        ring=np.repeat(np.arange(8), 16),
        shape=(8, 16) if organised else None,
        fields={"t": np.arange(128, dtype=np.uint32)},
        frame_id="os_sensor",
    )


@needs_ros
@pytest.mark.parametrize("organised", [True, False])
def test_pointcloud2_round_trip(rng: np.random.Generator, organised: bool) -> None:
    from pivot_nav.ros.convert import cloud_from_msg, cloud_to_msg

    c = _cloud(rng, organised)
    msg = cloud_to_msg(c, t_ns=1_500_000_123, frame_id="os_sensor")
    assert [f.name for f in msg.fields] == ["x", "y", "z", "intensity", "ring", "t"]
    assert msg.point_step == 22 and msg.header.stamp.sec == 1 and msg.header.stamp.nanosec == 500_000_123
    back = cloud_from_msg(msg)
    np.testing.assert_array_equal(back.xyz, c.xyz)
    np.testing.assert_array_equal(back.intensity, c.intensity)
    np.testing.assert_array_equal(back.ring, c.ring)
    np.testing.assert_array_equal(back.fields["t"], c.fields["t"])
    assert back.shape == c.shape and back.stamp_ns == 1_500_000_123


@needs_ros
def test_pointcloud2_other_layout_big_endian_padding(rng: np.random.Generator) -> None:
    from sensor_msgs.msg import PointCloud2, PointField

    from pivot_nav.ros.convert import cloud_from_msg

    # A driver layout: float64 x/y/z big-endian with 4 bytes of padding, no intensity, 2 rows padded.
    n_w, n_h = 5, 2
    dt = np.dtype({"names": ["x", "y", "z"], "formats": [">f8"] * 3, "offsets": [0, 8, 16], "itemsize": 28})
    pts = np.zeros(n_w * n_h, dtype=dt)
    xyz = rng.normal(0, 3, (n_w * n_h, 3))
    for k, name in enumerate("xyz"):
        pts[name] = xyz[:, k]
    rows = pts.view(np.uint8).reshape(n_h, n_w * 28)
    data = np.concatenate([rows, np.zeros((n_h, 4), np.uint8)], axis=1).tobytes()  # row_step padding
    m = PointCloud2(height=n_h, width=n_w, point_step=28, row_step=n_w * 28 + 4, is_bigendian=True)
    m.fields = [
        PointField(name=k, offset=8 * i, datatype=PointField.FLOAT64, count=1) for i, k in enumerate("xyz")
    ]
    m.data = data
    c = cloud_from_msg(m)
    np.testing.assert_allclose(c.xyz, xyz.astype(np.float32))
    assert c.intensity is None and c.shape == (2, 5)
    m.row_step = n_w * 28
    m.data = data[:-10]
    with pytest.raises(CloudError, match="truncated"):
        cloud_from_msg(m)


@needs_ros
def test_odom_pose_and_sensor_pose() -> None:
    from nav_msgs.msg import Odometry

    from pivot_nav.ros.convert import odom_pose, quaternion_from_yaw, sensor_pose
    from pivot_nav.transforms import pose_to_matrix

    o = Odometry()
    o.pose.pose.position.x, o.pose.pose.position.y, o.pose.pose.position.z = 2.0, -1.0, 0.3
    o.pose.pose.orientation = quaternion_from_yaw(0.5 * math.pi)
    p = odom_pose(o)
    np.testing.assert_allclose(p, [2.0, -1.0, 0.3, 0.0, 0.0, 0.5 * math.pi], atol=1e-12)
    T = sensor_pose(p, pose_to_matrix(np.array([0.25, 0.0, 0.95, 0.0, 0.0, 0.0])))
    np.testing.assert_allclose(T[:3, 3], [2.0, -0.75, 1.25], atol=1e-12)  # 0.25 m ahead = +y when facing +y
    o.pose.pose.orientation.w = 0.0
    o.pose.pose.orientation.z = 0.0
    assert not np.isfinite(odom_pose(o)).any()


@needs_ros
def test_costmap_grid_markers_and_twist() -> None:
    from pivot_nav.ros.convert import costmap_to_msg, regions_to_markers, twist_msg

    cm = Costmap.empty(size_x=3.0, size_y=2.0, resolution=0.5, center=(0.5, -1.0))
    assert cm.shape == (4, 6) and cm.origin == (-1.0, -2.0)
    cm.lethal[1, 2] = True
    cm.cost[1, 2] = 1.0
    cm.unknown[3, 5] = True
    grid = costmap_to_msg(cm, t_ns=0, frame_id="odom")
    data = np.asarray(grid.data, dtype=np.int8).reshape(4, 6)
    assert (grid.info.width, grid.info.height, grid.info.resolution) == (6, 4, 0.5)
    assert (grid.info.origin.position.x, grid.info.origin.position.y) == (-1.0, -2.0)
    assert data[1, 2] == 100 and data[3, 5] == -1 and data[0, 0] == 0
    np.testing.assert_array_equal(data, cm.to_occupancy_grid())

    class Rec:
        region_id, cls, tau, scores = "r1", "caution", 0.61, (0.5, 0.7, 0.4)
        polygon = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])

    arr = regions_to_markers([Rec()], t_ns=0, frame_id="odom")
    clear_all, line, text = arr.markers
    assert clear_all.action == clear_all.DELETEALL
    assert len(line.points) == 4 and (line.color.r, line.color.g) == (1.0, 0.65)
    assert text.text == "r1 caution tau=0.61 P=0.50 V=0.70 S=0.40"
    # Cells that inherited the answer by propagation, and an answer reused from the cache.
    Rec.inherited_xy, Rec.resolution = np.array([[2.1, 0.1], [2.3, 0.1], [2.5, 0.1]]), 0.2
    Rec.reused_from = None
    clear_all, line, text, cells = regions_to_markers([Rec()], t_ns=0, frame_id="odom").markers
    assert cells.ns == "pivot_regions_inherited" and len(cells.points) == 3 and cells.type == cells.POINTS
    assert text.text.endswith("+3 cells inherited")
    Rec.reused_from, Rec.inherited_xy = ["r4", "r7", "r9"], None
    (_, _, text) = regions_to_markers([Rec()], t_ns=0, frame_id="odom").markers
    assert text.text == "r1 caution tau=0.61 reused from r4, r7, r9"
    tw = twist_msg(0.8, -0.2, stamped=True, t_ns=2_000_000_000, frame_id="base_link")
    assert (tw.twist.linear.x, tw.twist.angular.z, tw.header.stamp.sec) == (0.8, -0.2, 2)


@needs_ros
def test_arguments_before_ros_args_are_bad_input(tmp_path, monkeypatch: pytest.MonkeyPatch) -> None:
    from typer.testing import CliRunner

    from pivot_nav.cli.main import build_app

    monkeypatch.chdir(tmp_path)
    r = CliRunner().invoke(build_app(), ["ros", "run", "--geometry-only", "--taught-pth", "x.csv"])
    assert r.exit_code == 2
    assert "--ros-args" in r.output
    assert not (tmp_path / "runs").exists()  # refused before any run dir is made
