"""Foxglove well-known messages built from dockpilot's records (the official SDK schemas).

Frames (right-handed, z up; the dock frame is the one of THEORY.md, x into the dock):

    dock ──FrameTransform──> base_link         the estimate (EKF)
    dock ──FrameTransform──> base_link_truth   ground truth (SIL only)

Topics: `/tf` (foxglove.FrameTransform, both transforms), `/pose/estimate`, `/pose/truth`,
`/pose/staging` (foxglove.PoseInFrame), `/scene` (foxglove.SceneUpdate: the dock and the
planned path), `/log` (foxglove.Log: mission events and faults). The message classes and their
schemas are the Foxglove SDK's own, so Foxglove's 3D, map and log panels work without set-up.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from foxglove.messages import (
    Color,
    CubePrimitive,
    FrameTransform,
    LinePrimitive,
    LinePrimitiveLineType,
    Log,
    LogLevel,
    Point3,
    Pose,
    PoseInFrame,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    Timestamp,
    Vector3,
)

DOCK_FRAME = "dock"
BASE_FRAME = "base_link"
TRUTH_FRAME = "base_link_truth"
TF_TOPIC = "/tf"
POSE_ESTIMATE_TOPIC = "/pose/estimate"
POSE_TRUTH_TOPIC = "/pose/truth"
POSE_STAGING_TOPIC = "/pose/staging"
SCENE_TOPIC = "/scene"
LOG_TOPIC = "/log"
FOXGLOVE_TOPICS: dict[str, type] = {
    TF_TOPIC: FrameTransform,
    POSE_ESTIMATE_TOPIC: PoseInFrame,
    POSE_TRUTH_TOPIC: PoseInFrame,
    POSE_STAGING_TOPIC: PoseInFrame,
    SCENE_TOPIC: SceneUpdate,
    LOG_TOPIC: Log,
}
"""Every Foxglove channel dockpilot writes: topic -> SDK message class (its schema)."""


def stamp(t_s: float) -> Timestamp:
    """Foxglove timestamp of a log time t_s [s] (the same instant as the MCAP log_time)."""
    ns = int(round(t_s * 1e9))
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def yaw_quaternion(yaw_rad: float) -> Quaternion:
    """Rotation about +z by yaw_rad [rad] as a unit quaternion."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw_rad), w=math.cos(0.5 * yaw_rad))


def _pose(p: Mapping[str, Any]) -> tuple[Vector3, Quaternion] | None:
    """(translation, rotation) of a record's {x_m, y_m, yaw_rad}, None if a value is missing."""
    x, y, yaw = p.get("x_m"), p.get("y_m"), p.get("yaw_rad")
    if x is None or y is None or yaw is None:
        return None
    return Vector3(x=float(x), y=float(y), z=0.0), yaw_quaternion(float(yaw))


def tick_messages(rec: Mapping[str, Any], t_s: float) -> list[tuple[str, Any]]:
    """(topic, message) pairs of one /tick record: transforms and poses of estimate and truth."""
    ts = stamp(t_s)
    out: list[tuple[str, Any]] = []
    for group, child, topic in (("est", BASE_FRAME, POSE_ESTIMATE_TOPIC),
                                ("truth", TRUTH_FRAME, POSE_TRUTH_TOPIC)):
        p = rec.get(group)
        pose = _pose(p) if isinstance(p, Mapping) else None
        if pose is None:
            continue
        out.append((TF_TOPIC, FrameTransform(timestamp=ts, parent_frame_id=DOCK_FRAME,
                                             child_frame_id=child, translation=pose[0],
                                             rotation=pose[1])))
        out.append((topic, PoseInFrame(timestamp=ts, frame_id=DOCK_FRAME,
                                       pose=Pose(position=pose[0], orientation=pose[1]))))
    return out


def _staging_and_dock(config: Mapping[str, Any]) -> tuple[list[float], list[float]] | None:
    """(staging [x, y, yaw], dock [x, y, yaw]) from the logged controller configuration."""
    mission = (config.get("controller") or {}).get("mission") or {}
    staging, dock = mission.get("staging_pose_dock"), mission.get("dock_pose_dock")
    if not (isinstance(staging, list) and len(staging) == 3):
        return None
    if not (isinstance(dock, list) and len(dock) == 3):
        dock = [0.0, 0.0, 0.0]
    return [float(v) for v in staging], [float(v) for v in dock]


def config_messages(config: Mapping[str, Any], t_s: float = 0.0) -> list[tuple[str, Any]]:
    """Messages the run's configuration implies: the staging pose, the dock and planned path."""
    poses = _staging_and_dock(config)
    if poses is None:
        return []
    staging, dock = poses
    ts = stamp(t_s)
    out: list[tuple[str, Any]] = [(POSE_STAGING_TOPIC, PoseInFrame(
        timestamp=ts, frame_id=DOCK_FRAME,
        pose=Pose(position=Vector3(x=staging[0], y=staging[1], z=0.0),
                  orientation=yaw_quaternion(staging[2]))))]
    dock_entity = SceneEntity(
        timestamp=ts, frame_id=DOCK_FRAME, id="dock",
        cubes=[CubePrimitive(
            pose=Pose(position=Vector3(x=dock[0] + 0.05, y=dock[1], z=0.15),
                      orientation=yaw_quaternion(dock[2])),
            size=Vector3(x=0.1, y=0.5, z=0.3), color=Color(r=0.2, g=0.2, b=0.2, a=1.0))])
    path_entity = SceneEntity(
        timestamp=ts, frame_id=DOCK_FRAME, id="planned_path",
        lines=[LinePrimitive(
            type=LinePrimitiveLineType.LineStrip, thickness=0.02,
            points=[Point3(x=staging[0], y=staging[1], z=0.0), Point3(x=dock[0], y=dock[1], z=0.0)],
            color=Color(r=0.1, g=0.6, b=0.1, a=1.0))])
    out.append((SCENE_TOPIC, SceneUpdate(entities=[dock_entity, path_entity])))
    return out


def event_log(ev: Mapping[str, Any], t_s: float) -> Log:
    """foxglove.Log of a mission event: INFO for phase changes, WARNING for retries, ERROR else."""
    text = str(ev.get("event", ev))
    phase = str(ev.get("phase", ""))
    level = LogLevel.Info
    if phase in ("SAFE_STOP", "ABORTED") or "fault" in text.lower():
        level = LogLevel.Error
    elif "retry" in text.lower() or phase == "BACKOUT":
        level = LogLevel.Warning
    reason = ev.get("reason") or ""
    return Log(timestamp=stamp(t_s), level=level, name="dockpilot.mission",
               message=text + (f" ({reason})" if reason else ""))


def fault_log(fault: str, t_s: float) -> Log:
    """foxglove.Log of a fault that appeared (WARNING) or cleared (INFO, fault == '')."""
    if fault:
        return Log(timestamp=stamp(t_s), level=LogLevel.Warning, name="dockpilot.fault",
                   message=f"fault: {fault}")
    return Log(timestamp=stamp(t_s), level=LogLevel.Info, name="dockpilot.fault",
               message="fault cleared")
