"""`dockpilot track`: pure-pursuit path-tracking evaluation on a course (for tuning).

Simulation (lockstep, no wall clock): the rear-axle kinematic bicycle (wheelbase 2.9 m,
steering limit 45 deg, steering applied instantly) starts at the course's first vertex with
zero heading error (or the CSV's ``# initial_yaw_rad``) at rest. Each tick of dt:
pure pursuit (controller.pure_pursuit) gives a speed setpoint and a steering angle; a PI speed
loop (controller.longitudinal, with drag feed-forward) gives a drive force u [N] to the cruise
plant (5.8) m v' = -k v + u (m = 1500 kg, k = 60 N s/m, |u| <= 4500 N), integrated exactly
(zero-order hold); the rear axle moves along the exact arc at the tick's mean speed.

The run ends when pure pursuit reports the end of the path (or after 3 * length / speed + 30 s).
`circle:R` is two laps of a CCW circle of radius R (``circle:R:LAPS`` for another count), so a
1.5 m/s run on circle:5 lasts about 42 s; `scurve` is y = 3 sin(x/4), x in [0, 60] m. A negative
--speed drives the course backwards (vehicle facing against the path direction).

Figures: cross-track error = signed distance of the rear axle from the course polyline, sampled
every tick: RMS and max |.| over the run, and RMS after settling (t >= 10 s; null in --json if
the run is shorter).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path as FsPath

import numpy as np

from controller.angles import wrap_angle
from controller.kinematics import rear_axle_step
from controller.longitudinal import PIController, PIParams
from controller.path import Path, circle_path, path_from_csv_text, scurve_path
from controller.pure_pursuit import PurePursuit, PurePursuitParams
from controller.types import Pose2D

COURSE_FORMS = "'circle:R' (R > 0 m, optional ':LAPS'), 'scurve', or a path to a CSV file"
SETTLE_S = 10.0
"""Samples before this time [s] are excluded from settled_rms_m."""

WHEELBASE_M = 2.9
STEER_LIMIT_RAD = math.radians(45.0)
MASS_KG = 1500.0
DRAG_NSPM = 60.0
FORCE_MAX_N = 4500.0


@dataclass(frozen=True, slots=True)
class TrackResult:
    """Figures of one tracking run (lengths [m], times [s], speeds [m/s])."""

    course: str
    speed_mps: float
    dt_s: float
    path_length_m: float
    cross_track_rms_m: float
    cross_track_max_m: float
    settled_rms_m: float | None
    duration_s: float
    reached_end: bool
    end_error_m: float
    mean_speed_mps: float
    steer_saturated_fraction: float
    samples: int


def parse_course(spec: str) -> Path:
    """Build the course Path from a --course value; ValueError names the value and the forms."""
    text = spec.strip()
    if text.lower() == "scurve":
        return scurve_path()
    if text.lower().startswith("circle:"):
        parts = text.split(":")[1:]
        if len(parts) not in (1, 2):
            raise ValueError(f"--course {spec!r}: expected {COURSE_FORMS}")
        try:
            radius = float(parts[0])
            laps = float(parts[1]) if len(parts) == 2 else 2.0
        except ValueError:
            raise ValueError(
                f"--course {spec!r}: radius/laps are not numbers; expected {COURSE_FORMS}"
            ) from None
        if not (math.isfinite(radius) and radius > 0.0):
            raise ValueError(
                f"--course {spec!r}: radius {radius!r} m; expected a number > 0 in {COURSE_FORMS}"
            )
        if not (math.isfinite(laps) and laps > 0.0):
            raise ValueError(
                f"--course {spec!r}: laps {laps!r}; expected a number > 0 in {COURSE_FORMS}"
            )
        return circle_path(radius, laps=laps)
    file = FsPath(text)
    if file.suffix.lower() == ".csv" or file.exists():
        if not file.is_file():
            raise ValueError(f"--course {spec!r}: no such file; expected {COURSE_FORMS}")
        return path_from_csv_text(file.read_text(encoding="utf-8"), source=str(file))
    raise ValueError(f"--course {spec!r}: unknown course; expected {COURSE_FORMS}")


def simulate_track(path: Path, speed_mps: float, dt_s: float = 0.01,
                   params: PurePursuitParams | None = None) -> TrackResult:
    """Drive `path` at speed_mps [m/s] (negative = reverse) with ticks of dt_s [s]."""
    if not (math.isfinite(speed_mps) and speed_mps != 0.0):
        raise ValueError(f"--speed {speed_mps!r}: expected a non-zero number [m/s]")
    if not (math.isfinite(dt_s) and 0.0 < dt_s <= 0.1):
        raise ValueError(f"--dt {dt_s!r}: expected a number in (0, 0.1] s")
    pp_params = params if params is not None else PurePursuitParams(
        wheelbase_m=WHEELBASE_M, steer_limit_rad=STEER_LIMIT_RAD)
    pursuit = PurePursuit(path, pp_params)
    # PI on force: critically damped speed loop, omega_n = 1.5 rad/s, drag feed-forward.
    omega_n = 1.5
    speed_loop = PIController(PIParams(
        k_p=2.0 * omega_n * MASS_KG - DRAG_NSPM, k_i=omega_n**2 * MASS_KG, k_ff=DRAG_NSPM,
        u_min=-FORCE_MAX_N, u_max=FORCE_MAX_N))
    decay = math.exp(-DRAG_NSPM * dt_s / MASS_KG)

    x0, y0 = path.vertex(0)
    yaw0 = path.start_yaw_rad + (math.pi if speed_mps < 0.0 else 0.0)
    pose = Pose2D(x0, y0, wrap_angle(yaw0))
    v = 0.0
    t = 0.0
    t_max = 3.0 * path.length_m / abs(speed_mps) + 30.0
    cross: list[float] = []
    times: list[float] = []
    saturated = 0
    reached = False
    distance = 0.0
    while t < t_max:
        setpoint, status = pursuit.step(pose, v, speed_mps)
        cross.append(status.cross_track_m)
        times.append(t)
        saturated += status.saturated
        if status.at_end:
            reached = True
            break
        force, _ = speed_loop.step(setpoint.longitudinal, v, dt_s)
        v_next = v * decay + (1.0 - decay) * force / DRAG_NSPM
        v_mean = 0.5 * (v + v_next)
        pose = rear_axle_step(pose, v_mean, setpoint.steer_rad, dt_s, WHEELBASE_M)
        distance += abs(v_mean) * dt_s
        v = v_next
        t += dt_s
    ct = np.abs(np.asarray(cross))
    tt = np.asarray(times)
    settled = ct[tt >= SETTLE_S]
    end_x, end_y = path.vertex(path.n_vertices - 1)
    return TrackResult(
        course=path.name,
        speed_mps=speed_mps,
        dt_s=dt_s,
        path_length_m=path.length_m,
        cross_track_rms_m=float(np.sqrt(np.mean(ct**2))),
        cross_track_max_m=float(np.max(ct)),
        settled_rms_m=float(np.sqrt(np.mean(settled**2))) if settled.size else None,
        duration_s=t,
        reached_end=reached,
        end_error_m=math.hypot(pose.x_m - end_x, pose.y_m - end_y),
        mean_speed_mps=distance / t if t > 0.0 else 0.0,
        steer_saturated_fraction=saturated / len(cross),
        samples=len(cross),
    )


def run_track(course: str, speed_mps: float, dt_s: float = 0.01,
              params: PurePursuitParams | None = None) -> TrackResult:
    """Parse `course` (see COURSE_FORMS) and simulate it: the function the CLI and tests call."""
    return simulate_track(parse_course(course), speed_mps, dt_s, params)


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the `track` arguments."""
    parser.add_argument("--course", required=True,
                        help="circle:R[:LAPS] (default 2 laps), scurve, or FILE.csv (x_m,y_m "
                             "per line, optional header, '# initial_yaw_rad: A' comment)")
    parser.add_argument("--speed", type=float, default=1.5,
                        help="speed reference [m/s], negative = reverse (default 1.5)")
    parser.add_argument("--dt", type=float, default=0.01, help="tick period [s] (default 0.01)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    d = PurePursuitParams()
    parser.add_argument("--k-dd", type=float, default=d.k_dd_s,
                        help=f"lookahead gain K_dd [s] (default {d.k_dd_s:g})")
    parser.add_argument("--lookahead-min", type=float, default=d.lookahead_min_m,
                        help=f"minimum lookahead [m] (default {d.lookahead_min_m:g})")
    parser.add_argument("--lookahead-max", type=float, default=d.lookahead_max_m,
                        help=f"maximum lookahead [m] (default {d.lookahead_max_m:g})")
    parser.add_argument("--lat-accel-max", type=float, default=d.lat_accel_max_mps2,
                        help="lateral acceleration limit for the curvature speed cap [m/s^2] "
                             f"(default {d.lat_accel_max_mps2:g})")


def run(args: argparse.Namespace) -> int:
    """Run the evaluation and print the figures; exit 2 on a bad argument."""
    try:
        params = PurePursuitParams(
            wheelbase_m=WHEELBASE_M, steer_limit_rad=STEER_LIMIT_RAD, k_dd_s=args.k_dd,
            lookahead_min_m=args.lookahead_min, lookahead_max_m=args.lookahead_max,
            lat_accel_max_mps2=args.lat_accel_max)
        result = run_track(args.course, args.speed, args.dt, params)
    except (ValueError, OSError) as exc:
        print(f"dockpilot track: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(asdict(result)))
        return 0
    settled = "n/a (run < 10 s)" if result.settled_rms_m is None else (
        f"{1e3 * result.settled_rms_m:.3f} mm")
    print(f"course {result.course}: {result.path_length_m:.2f} m at {result.speed_mps:g} m/s, "
          f"dt {result.dt_s:g} s")
    print(f"  cross-track RMS       {1e3 * result.cross_track_rms_m:.3f} mm")
    print(f"  cross-track max       {1e3 * result.cross_track_max_m:.3f} mm")
    print(f"  RMS after {SETTLE_S:g} s        {settled}")
    print(f"  duration              {result.duration_s:.2f} s "
          f"({'end reached' if result.reached_end else 'time limit, end NOT reached'}, "
          f"end error {result.end_error_m:.3f} m)")
    print(f"  steering saturated    {100.0 * result.steer_saturated_fraction:.1f} % of ticks")
    return 0
