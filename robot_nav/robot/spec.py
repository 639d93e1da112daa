"""Robot spec from any differential-drive URDF, via Pinocchio.

    python -c "from robot_nav.robot import load_robot_spec; print(load_robot_spec())"
    robot-nav limits --json l.json \
        --robot ../shared/robots/turtlebot3_description/urdf/turtlebot3_waffle_pi.urdf

`load_robot_spec(urdf, config)` reads everything the stack needs from the URDF:

- wheel joints: continuous/revolute joints whose axis is lateral (|axis . y_base| >= 0.9) in `base_link`,
  exactly one on each side (y > 0 left); override with `RobotConfig.wheel_joints`;
- wheel radius: from the wheel link's collision geometry (the largest distance of the geometry from the
  wheel axis: a cylinder's radius, a sphere's radius, a mesh's vertices);
- track width: distance between the two wheel joint origins;
- camera: `T_base_camera`, the REP-103 optical frame (x right, y down, z forward) in `base_link`. Auto-detect
  prefers a frame ending in `optical_frame`; a frame without "optical" in its name is taken as a body-style
  frame (x forward, z up) and rotated into the optical convention. A URDF with no camera gets a virtual one
  on top of the robot (warning + limit note);
- limits: `wheel_speed_max` from `<limit velocity>`, `v_max = r * wheel_speed_max`,
  `omega_max = 2 r wheel_speed_max / track`; every one overridable by `RobotConfig`; when the URDF has no
  wheel velocity limit, published limits (`presets.py`) are used and recorded in `limit_notes`.

Before Pinocchio sees the file, it is sanitized into `RobotSpec.sim_urdf_path` (under
`robot_nav.paths.cache_dir()`): `package://` and relative mesh URIs become absolute paths, meshes PyBullet
cannot read are converted (trimesh) to OBJ, missing or broken meshes are replaced by a box of the link's
inertia-equivalent size (with a warning naming the file), and links without `<inertial>` get a tiny one
(PyBullet would otherwise give each such link 1 kg). Load that copy in PyBullet with
`robot_nav.robot.pybullet_setup.load_robot(client, spec)`.
"""

from __future__ import annotations

import hashlib
import math
import os
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from robot_nav import paths
from robot_nav.errors import ConfigError, URDFError
from robot_nav.robot.presets import published_limits
from robot_nav.robot.types import CameraIntrinsics

# Rotation taking optical-frame vectors into a body-style camera frame (x forward, y left, z up):
# optical z (forward) -> body x, optical x (right) -> body -y, optical y (down) -> body -z.
R_BODY_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
_PYBULLET_MESH_EXT = (".stl", ".obj")
_LATERAL_COS = 0.9  # |axis . y| needed for a joint to count as a wheel axle
_TINY_MASS = 1e-3  # [kg] given to links without <inertial> in the simulation copy
MAX_PROFILE_DURATION = 1000.0  # [s] longest worst-case wheel profile (a full reversal) the limiter accepts
MIN_TIME_SCALE = 1e-4  # [s] shortest accepted W/A and A/J (below it Ruckig's phases are rounding noise)
_INERTIA_SLACK = 0.05  # relative slack of the triangle inequality of principal moments of inertia


def _positive(name: str, value: float | None, allow_none: bool = True) -> None:
    if value is None:
        if allow_none:
            return
        raise ConfigError(f"RobotConfig.{name} must be set")
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or value <= 0
    ):
        raise ConfigError(f"RobotConfig.{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class RobotConfig:
    """User overrides of what is read from the URDF, plus the limits a URDF cannot carry."""

    wheel_joints: tuple[str, str] | None = None  # (left, right) joint names; None = auto-detect
    wheel_radius: float | None = None  # [m] None = from the wheel links' collision geometry
    camera_frame: str | None = None  # URDF frame of the RGB-D camera; None = auto-detect
    wheel_speed_max: float | None = None  # [rad/s] None = from the URDF's wheel <limit velocity>
    v_max: float | None = None  # [m/s] None = wheel_radius * wheel_speed_max
    omega_max: float | None = None  # [rad/s] None = 2 * wheel_radius * wheel_speed_max / track_width
    a_max: float = 0.8  # [m/s^2] forward acceleration limit
    alpha_max: float | None = None  # [rad/s^2] yaw acceleration limit; None = 2 a_max / track_width
    #   (the same wheel acceleration as a_max, so the limiter's wheel-space bounds lose nothing)
    j_max: float = 4.0  # [m/s^3] forward jerk limit
    jerk_omega_max: float | None = None  # [rad/s^3] yaw jerk limit; None = 2 j_max / track_width
    camera_hfov_deg: float = 79.0  # [deg] horizontal field of view (Habitat's default agent)
    image_width: int = 128  # [px]
    image_height: int = 128  # [px]
    depth_near: float = 0.05  # [m] near clip of the depth sensor
    depth_far: float = 10.0  # [m] max range of the depth sensor
    use_presets: bool = True  # use published limits (presets.py) when the URDF has no wheel limits
    sim_sphere_wheels: bool = True  # sim copy: wheel collision = sphere of the wheel radius (no rim scrub)

    def __post_init__(self) -> None:
        if self.wheel_joints is not None:
            joints = tuple(self.wheel_joints)
            if len(joints) != 2 or not all(isinstance(j, str) and j.strip() for j in joints):
                raise ConfigError(
                    f"RobotConfig.wheel_joints must be two joint names (left, right), got {joints!r}"
                )
            if joints[0] == joints[1]:
                raise ConfigError(f"RobotConfig.wheel_joints must name two different joints, got {joints!r}")
            object.__setattr__(self, "wheel_joints", (joints[0].strip(), joints[1].strip()))
        if self.camera_frame is not None and (
            not isinstance(self.camera_frame, str) or not self.camera_frame
        ):
            raise ConfigError(f"RobotConfig.camera_frame must be a frame name, got {self.camera_frame!r}")
        for name in ("wheel_radius", "wheel_speed_max", "v_max", "omega_max", "alpha_max", "jerk_omega_max"):
            _positive(name, getattr(self, name))
        for name in ("a_max", "j_max", "depth_near", "depth_far"):
            _positive(name, getattr(self, name), allow_none=False)
        if not (0.0 < float(self.camera_hfov_deg) < 180.0):
            raise ConfigError(
                f"RobotConfig.camera_hfov_deg must be in (0, 180), got {self.camera_hfov_deg!r}"
            )
        for name in ("image_width", "image_height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not (8 <= value <= 4096):
                raise ConfigError(f"RobotConfig.{name} must be an int in [8, 4096], got {value!r}")
        if self.depth_far <= self.depth_near:
            raise ConfigError(
                f"RobotConfig.depth_far ({self.depth_far}) must exceed depth_near ({self.depth_near})"
            )


@dataclass(frozen=True)
class RobotSpec:
    """Everything the stack needs to know about a differential-drive robot; built by `load_robot_spec`."""

    name: str  # URDF <robot name>
    urdf_path: Path  # the URDF as given
    sim_urdf_path: Path  # sanitized copy PyBullet must load (absolute meshes, stand-ins, tiny inertials)
    wheel_joints: tuple[str, str]  # (left, right)
    wheel_radius: float  # [m]
    track_width: float  # [m] distance between the wheel joint origins
    wheel_speed_max: float  # [rad/s] max |wheel angular speed|
    v_max: float  # [m/s]
    omega_max: float  # [rad/s]
    a_max: float  # [m/s^2]
    alpha_max: float  # [rad/s^2]
    j_max: float  # [m/s^3]
    jerk_omega_max: float  # [rad/s^3]
    camera_frame: str  # URDF frame of the camera (or "virtual_camera_optical_frame")
    T_base_camera: np.ndarray = field(compare=False, repr=False)  # (4, 4) optical frame in base_link
    intrinsics: CameraIntrinsics = field(default_factory=lambda: CameraIntrinsics.from_hfov(128, 128, 79.0))
    footprint_radius: float = 0.0  # [m] max horizontal extent of the collision geometry from base_link
    limit_notes: tuple[str, ...] = ()  # where each limit came from
    # --- additions (defaults so the agreed API stays valid) ---
    base_frame: str = "base_link"  # frame the kinematics and Pose2D refer to
    root_link: str = "base_link"  # URDF root link (PyBullet's base)
    T_root_base: np.ndarray = field(default_factory=lambda: np.eye(4), compare=False, repr=False)  # (4, 4)
    wheel_axis_signs: tuple[float, float] = (1.0, 1.0)  # joint velocity = sign * forward wheel speed
    wheel_effort_max: float | None = None  # [N m] from <limit effort>; None = not in the URDF
    axle_offset: tuple[float, float] = (0.0, 0.0)  # [m] axle midpoint (x, y) in base_link
    mass: float = 0.0  # [kg] total mass from the URDF inertials
    wheel_links: tuple[str, str] = ("", "")  # child links of the wheel joints
    mesh_warnings: tuple[str, ...] = ()  # meshes that were replaced by primitives
    camera_is_virtual: bool = False  # True when the URDF has no camera frame
    config: RobotConfig = field(default_factory=RobotConfig, compare=False, repr=False)

    @property
    def camera_height(self) -> float:  # [m] height of the optical centre above base_link
        return float(self.T_base_camera[2, 3])


# ----------------------------------------------------------------------------------------------------------
# URDF sanitizing (package:// resolution, mesh checks, stand-ins)
# ----------------------------------------------------------------------------------------------------------


def _package_root(urdf_path: Path, package: str) -> Path | None:
    """Walk up from the URDF to a folder named `package` or holding a package.xml whose <name> is it."""
    for folder in [urdf_path.parent, *urdf_path.parent.parents]:
        if folder.name == package:
            return folder
        pxml = folder / "package.xml"
        if pxml.is_file():
            try:
                name = ET.parse(pxml).getroot().findtext("name")
            except ET.ParseError:
                name = None
            if name is not None and name.strip() == package:
                return folder
        candidate = folder / package
        if candidate.is_dir() and (candidate / "package.xml").is_file():
            return candidate
    for entry in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if entry and (Path(entry) / package).is_dir():
            return Path(entry) / package
    return None


def resolve_mesh_uri(uri: str, urdf_path: Path) -> Path:
    """Absolute path of a URDF mesh URI (`package://NAME/rel`, `file://abs`, or a path relative to the URDF).

    A `package://` URI whose package cannot be found resolves to a non-existent path (the caller warns).
    """
    if uri.startswith("package://"):
        rest = uri[len("package://") :]
        package, _, rel = rest.partition("/")
        root = _package_root(urdf_path, package)
        if root is None:
            return urdf_path.parent / "__unresolved_package__" / package / rel
        return (root / rel).resolve()
    if uri.startswith("file://"):
        return Path(uri[len("file://") :]).resolve()
    p = Path(uri)
    return p if p.is_absolute() else (urdf_path.parent / p).resolve()


def _box_for_link(link: ET.Element) -> tuple[float, float, float]:
    """Size of the box with the link's mass and principal inertia (solid box), clipped to [0.01, 1] m."""
    inertial = link.find("inertial")
    if inertial is not None:
        try:
            m = float(inertial.find("mass").get("value"))  # type: ignore[union-attr]
            it = inertial.find("inertia")
            ixx, iyy, izz = (float(it.get(k, "0")) for k in ("ixx", "iyy", "izz"))  # type: ignore[union-attr]
            if m > 0:
                sq = [6.0 * (iyy + izz - ixx) / m, 6.0 * (ixx + izz - iyy) / m, 6.0 * (ixx + iyy - izz) / m]
                if all(s > 0 for s in sq):
                    sx, sy, sz = (min(max(math.sqrt(s), 0.01), 1.0) for s in sq)
                    return sx, sy, sz
        except (AttributeError, TypeError, ValueError):
            pass
    return 0.05, 0.05, 0.05


def _check_mesh(path: Path) -> str | None:
    """None if trimesh can read a non-empty mesh from `path`, else the reason."""
    if not path.is_file():
        return "file not found"
    try:
        import trimesh

        mesh = trimesh.load(str(path), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types on broken files
        return f"unreadable ({type(exc).__name__}: {exc})"
    if getattr(mesh, "vertices", None) is None or len(mesh.vertices) == 0 or len(mesh.faces) == 0:
        return "no triangles"
    return None


def _convert_to_obj(path: Path, out_dir: Path) -> Path:
    import trimesh

    digest = hashlib.sha1(str(path).encode() + str(path.stat().st_mtime_ns).encode()).hexdigest()[:10]
    out = out_dir / f"{path.stem}-{digest}.obj"
    if not out.is_file():
        mesh = trimesh.load(str(path), force="mesh", process=False)
        mesh.export(str(out))
    return out


def _sanitize(
    urdf_path: Path, root: ET.Element, source_text: str, stand_in_links: set[str] | None = None
) -> tuple[Path, list[str]]:
    """Write the simulation copy of the URDF; returns its path and the mesh warnings issued. The names of
    links whose collision mesh became a stand-in box are added to `stand_in_links`."""
    cache = paths.cache_dir() / "robots"
    mesh_dir = cache / "meshes"
    mesh_dir.mkdir(parents=True, exist_ok=True)
    notes: list[str] = []
    for link in root.iter("link"):
        for kind in ("visual", "collision"):
            for elem in link.findall(kind):
                geometry = elem.find("geometry")
                mesh = geometry.find("mesh") if geometry is not None else None
                if mesh is None:
                    continue
                uri = mesh.get("filename", "")
                resolved = resolve_mesh_uri(uri, urdf_path)
                problem = _check_mesh(resolved) if uri else "no filename attribute"
                if problem is None and resolved.suffix.lower() not in _PYBULLET_MESH_EXT:
                    try:
                        resolved = _convert_to_obj(resolved, mesh_dir)
                    except Exception as exc:
                        problem = f"cannot convert for PyBullet ({type(exc).__name__}: {exc})"
                if problem is None:
                    mesh.set("filename", str(resolved))
                    continue
                size = _box_for_link(link)
                msg = (
                    f"URDF {urdf_path.name}: {kind} mesh {uri!r} of link {link.get('name')!r} "
                    f"({resolved}): {problem}; using a {size[0]:.3f} x {size[1]:.3f} x {size[2]:.3f} m box"
                )
                warnings.warn(msg, stacklevel=3)
                notes.append(msg)
                if kind == "collision" and stand_in_links is not None:
                    stand_in_links.add(str(link.get("name")))
                assert geometry is not None
                geometry.remove(mesh)
                ET.SubElement(geometry, "box", {"size": f"{size[0]:.4g} {size[1]:.4g} {size[2]:.4g}"})
        if link.find("inertial") is None:
            inertial = ET.SubElement(link, "inertial")
            ET.SubElement(inertial, "origin", {"xyz": "0 0 0", "rpy": "0 0 0"})
            ET.SubElement(inertial, "mass", {"value": f"{_TINY_MASS:g}"})
            i = 0.4 * _TINY_MASS * 0.01**2
            ET.SubElement(
                inertial,
                "inertia",
                {"ixx": f"{i:g}", "iyy": f"{i:g}", "izz": f"{i:g}", "ixy": "0", "ixz": "0", "iyz": "0"},
            )
    return _write_sim_copy(urdf_path, root, source_text), notes


def _write_sim_copy(urdf_path: Path, root: ET.Element, source_text: str) -> Path:
    cache = paths.cache_dir() / "robots"
    cache.mkdir(parents=True, exist_ok=True)
    text = '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode")
    digest = hashlib.sha1((str(urdf_path) + source_text + text).encode()).hexdigest()[:12]
    out = cache / f"{urdf_path.stem}-{digest}.urdf"
    if not out.is_file() or out.read_text() != text:
        tmp = out.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(text)
        tmp.replace(out)
    return out


def _sphere_wheels(root: ET.Element, links: tuple[str, str], radius: float) -> None:
    """Replace the wheel links' collision geometry by one sphere of the wheel radius at the axle."""
    for link in root.iter("link"):
        if link.get("name") not in links:
            continue
        for col in link.findall("collision"):
            link.remove(col)
        col = ET.SubElement(link, "collision")
        ET.SubElement(col, "origin", {"xyz": "0 0 0", "rpy": "0 0 0"})
        geom = ET.SubElement(col, "geometry")
        ET.SubElement(geom, "sphere", {"radius": f"{radius:.9g}"})


# ----------------------------------------------------------------------------------------------------------
# Geometry helpers
# ----------------------------------------------------------------------------------------------------------


def _geom_points(geometry: object) -> np.ndarray:
    """Points on the surface extremes of a coal geometry, in its local frame, shape (N, 3)."""
    import coal

    if isinstance(geometry, coal.Box):
        h = np.asarray(geometry.halfSide, dtype=float)
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        return signs * h
    if isinstance(geometry, coal.Cylinder):
        t = np.linspace(0.0, 2.0 * math.pi, 256, endpoint=False)
        r, hl = float(geometry.radius), float(geometry.halfLength)
        ring = np.stack([r * np.cos(t), r * np.sin(t), np.zeros_like(t)], axis=1)
        return np.concatenate([ring + np.array([0.0, 0.0, hl]), ring - np.array([0.0, 0.0, hl])])
    if isinstance(geometry, coal.Sphere):
        t = np.linspace(0.0, 2.0 * math.pi, 256, endpoint=False)
        r = float(geometry.radius)
        c, s, z = r * np.cos(t), r * np.sin(t), np.zeros_like(t)
        return np.concatenate([np.stack([c, s, z], 1), np.stack([c, z, s], 1), np.stack([z, c, s], 1)])
    if isinstance(geometry, coal.Capsule):
        t = np.linspace(0.0, 2.0 * math.pi, 128, endpoint=False)
        r, hl = float(geometry.radius), float(geometry.halfLength)
        ring = np.stack([r * np.cos(t), r * np.sin(t), np.zeros_like(t)], axis=1)
        return np.concatenate(
            [
                ring + np.array([0.0, 0.0, hl]),
                ring - np.array([0.0, 0.0, hl]),
                [[0, 0, hl + r], [0, 0, -hl - r]],
            ]
        )
    vertices = getattr(geometry, "vertices", None)
    if callable(vertices):
        v = np.asarray(vertices(), dtype=float).reshape(-1, 3)
        if len(v):
            return v
    geometry.computeLocalAABB()  # type: ignore[attr-defined]
    box = geometry.aabb_local  # type: ignore[attr-defined]
    lo, hi = np.asarray(box.min_), np.asarray(box.max_)
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def _transform(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ T[:3, :3].T + T[:3, 3]


def _se3(M: object) -> np.ndarray:
    return np.asarray(M.homogeneous, dtype=float)  # type: ignore[attr-defined]


def _rpy_to_matrix(r: float, p: float, y: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


# ----------------------------------------------------------------------------------------------------------
# load_robot_spec
# ----------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _WheelCandidate:
    name: str
    joint_id: int
    position: np.ndarray  # (3,) joint origin in base_link
    axis: np.ndarray  # (3,) unit axis in base_link
    velocity_limit: float | None
    effort_limit: float | None
    child: str


def _parse(urdf_path: Path) -> tuple[ET.Element, str]:
    if not urdf_path.is_file():
        raise URDFError(f"URDF file not found: {urdf_path}")
    text = urdf_path.read_text(errors="replace")
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise URDFError(f"cannot parse URDF {urdf_path}: malformed XML ({exc})") from None
    if root.tag != "robot":
        raise URDFError(f"URDF {urdf_path}: root element is <{root.tag}>, expected <robot>")
    if root.find("link") is None:
        raise URDFError(f"URDF {urdf_path}: no <link> elements")
    return root, text


def _check_inertials(root: ET.Element, urdf_path: Path) -> None:
    """Refuse physically impossible <inertial>s: mass not finite and > 0, an inertia that is not finite,
    not positive semi-definite, or whose principal moments break the triangle inequality."""
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        where = f"URDF {urdf_path.name}: link {link.get('name')!r}"
        mass_el = inertial.find("mass")
        try:
            mass = float(mass_el.get("value", "nan")) if mass_el is not None else math.nan
        except ValueError:
            mass = math.nan
        if not (math.isfinite(mass) and mass > 0):
            got = mass_el.get("value") if mass_el is not None else "missing"
            raise URDFError(f"{where}: <mass value> must be finite and > 0 [kg], got {got!r}")
        it = inertial.find("inertia")
        if it is None:
            continue
        try:
            ixx, iyy, izz, ixy, ixz, iyz = (
                float(it.get(k, "0")) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")
            )
        except ValueError:
            raise URDFError(f"{where}: non-numeric <inertia> attribute") from None
        matrix = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        if not np.all(np.isfinite(matrix)):
            raise URDFError(f"{where}: <inertia> has a non-finite entry")
        moments = np.linalg.eigvalsh(matrix)
        scale = max(float(np.max(np.abs(moments))), 1e-300)
        if moments[0] < -1e-9 * scale:
            raise URDFError(
                f"{where}: <inertia> is not positive semi-definite (principal moments "
                f"{', '.join(f'{m:.3g}' for m in moments)} kg m^2)"
            )
        if moments[2] > (moments[0] + moments[1]) * (1 + _INERTIA_SLACK) + 1e-12 * scale:
            raise URDFError(
                f"{where}: <inertia> principal moments {', '.join(f'{m:.3g}' for m in moments)} kg m^2 "
                "break the triangle inequality (no rigid body has them)"
            )


def wheel_limits_problem(wheel_speed: float, wheel_accel: float, wheel_jerk: float) -> str | None:
    """Why the limiter cannot honour wheel-space limits W [rad/s], A [rad/s^2], J [rad/s^3] (None: it can).

    Refused: non-finite or non-positive values; a worst-case profile (full reversal -W -> +W starting at
    full acceleration the wrong way, 2 W / A + 4 A / J) longer than MAX_PROFILE_DURATION; time scales W / A
    or A / J shorter than MIN_TIME_SCALE (Ruckig's phase arithmetic loses its precision there).
    """
    named = (("wheel speed", wheel_speed), ("wheel acceleration", wheel_accel), ("wheel jerk", wheel_jerk))
    for label, value in named:
        if not (math.isfinite(value) and value > 0):
            return f"{label} bound {value!r} is not finite and > 0"
    t_speed, t_jerk = wheel_speed / wheel_accel, wheel_accel / wheel_jerk
    worst = 2.0 * t_speed + 4.0 * t_jerk
    if not worst <= MAX_PROFILE_DURATION:
        return (
            f"a full speed reversal would take {worst:.3g} s (> {MAX_PROFILE_DURATION:g} s; wheel speed "
            f"{wheel_speed:.4g} rad/s, acceleration {wheel_accel:.4g} rad/s^2, "
            f"jerk {wheel_jerk:.4g} rad/s^3): "
            + (
                "lower --wheel-speed-max / --v-max or raise --a-max"
                if 2.0 * t_speed >= 4.0 * t_jerk
                else "lower --a-max or raise --j-max"
            )
        )
    if t_speed < MIN_TIME_SCALE:
        return (
            f"full wheel speed {wheel_speed:.4g} rad/s is reached in {t_speed:.3g} s "
            f"(< {MIN_TIME_SCALE:g} s) at acceleration {wheel_accel:.4g} rad/s^2: lower --a-max or raise "
            "--wheel-speed-max"
        )
    if t_jerk < MIN_TIME_SCALE:
        return (
            f"full wheel acceleration {wheel_accel:.4g} rad/s^2 is reached in {t_jerk:.3g} s "
            f"(< {MIN_TIME_SCALE:g} s) at jerk {wheel_jerk:.4g} rad/s^3: lower --j-max or raise --a-max"
        )
    return None


def _xml_joint_info(root: ET.Element) -> dict[str, dict[str, object]]:
    info: dict[str, dict[str, object]] = {}
    for joint in root.iter("joint"):
        name = joint.get("name", "")
        axis_el = joint.find("axis")
        axis = np.array([1.0, 0.0, 0.0])
        if axis_el is not None and axis_el.get("xyz"):
            try:
                axis = np.array([float(v) for v in axis_el.get("xyz", "").split()], dtype=float)
            except ValueError:
                raise URDFError(f"joint {name!r}: bad <axis xyz={axis_el.get('xyz')!r}>") from None
        limit = joint.find("limit")
        vel = eff = None
        if limit is not None:
            try:
                vel = float(limit.get("velocity")) if limit.get("velocity") else None
                eff = float(limit.get("effort")) if limit.get("effort") else None
            except ValueError:
                raise URDFError(f"joint {name!r}: non-numeric <limit> attribute") from None
        child = joint.find("child")
        info[name] = {
            "type": joint.get("type", ""),
            "axis": axis,
            "velocity": vel if vel is not None and math.isfinite(vel) and vel > 0 else None,
            "effort": eff if eff is not None and math.isfinite(eff) and eff > 0 else None,
            "child": child.get("link", "") if child is not None else "",
        }
    return info


def load_robot_spec(urdf: str | Path | None = None, config: RobotConfig | None = None) -> RobotSpec:
    """Read a differential-drive robot's spec from its URDF (None: our robot `rn_diffbot`).

    Raises `URDFError` for an unusable URDF (missing file, malformed XML, no or ambiguous wheels, an unknown
    joint or camera frame, no wheel velocity limit and no override); `ConfigError` for bad overrides.
    Missing/broken meshes only warn (`warnings.warn`) and get a primitive stand-in in `sim_urdf_path`.
    """
    import pinocchio as pin

    config = config or RobotConfig()
    urdf_path = Path(urdf) if urdf is not None else paths.default_robot_urdf()
    urdf_path = urdf_path.expanduser()
    root, text = _parse(urdf_path.resolve())
    name = root.get("name") or urdf_path.stem
    joint_xml = _xml_joint_info(root)
    _check_inertials(root, urdf_path)
    stand_ins: set[str] = set()
    sim_path, mesh_notes = _sanitize(urdf_path.resolve(), root, text, stand_ins)

    try:
        model = pin.buildModelFromUrdf(str(sim_path))
        gmodel = pin.buildGeomFromUrdf(model, str(sim_path), pin.GeometryType.COLLISION)
    except Exception as exc:  # pinocchio raises ValueError/RuntimeError on bad URDFs
        raise URDFError(f"Pinocchio cannot load URDF {urdf_path}: {exc}") from None
    data = model.createData()
    q0 = pin.neutral(model)
    pin.forwardKinematics(model, data, q0)
    pin.updateFramePlacements(model, data)

    body_frames = [f.name for f in model.frames if f.type == pin.FrameType.BODY]
    root_link = body_frames[0] if body_frames else "base_link"
    base_frame = "base_link" if model.existFrame("base_link") else root_link
    T_root_base = _se3(data.oMf[model.getFrameId(base_frame)])
    T_base_world = np.linalg.inv(T_root_base)

    # ---- wheel joints
    candidates: list[_WheelCandidate] = []
    revolute: dict[str, _WheelCandidate] = {}
    for jid in range(1, model.njoints):
        jname = model.names[jid]
        xml = joint_xml.get(jname, {})
        if xml.get("type") not in ("continuous", "revolute") or model.joints[jid].nv != 1:
            continue
        T = T_base_world @ _se3(data.oMi[jid])
        axis = T[:3, :3] @ np.asarray(xml["axis"], dtype=float)
        axis = axis / max(np.linalg.norm(axis), 1e-12)
        cand = _WheelCandidate(
            jname, jid, T[:3, 3].copy(), axis, xml.get("velocity"), xml.get("effort"), str(xml.get("child"))
        )  # type: ignore[arg-type]
        revolute[jname] = cand
        if abs(axis[1]) >= _LATERAL_COS and abs(cand.position[1]) > 1e-3:
            candidates.append(cand)

    if config.wheel_joints is not None:
        chosen = []
        for jname in config.wheel_joints:
            if jname not in revolute:
                known = ", ".join(sorted(revolute)) or "none"
                raise URDFError(
                    f"URDF {urdf_path.name}: wheel joint {jname!r} is not a continuous/revolute joint "
                    f"(revolute/continuous joints: {known})"
                )
            chosen.append(revolute[jname])
        left, right = chosen
        if abs(left.axis[1]) < _LATERAL_COS or abs(right.axis[1]) < _LATERAL_COS:
            raise URDFError(
                f"URDF {urdf_path.name}: wheel joints {config.wheel_joints} must rotate about the lateral y "
                f"axis of {base_frame}; axes are {np.round(left.axis, 3).tolist()}, "
                f"{np.round(right.axis, 3).tolist()}"
            )
        if not left.position[1] > right.position[1]:
            raise URDFError(
                f"URDF {urdf_path.name}: left wheel {left.name!r} (y={left.position[1]:.3f}) must be left of "
                f"right wheel {right.name!r} (y={right.position[1]:.3f}); swap them in --wheel-joints"
            )
    else:
        lefts = [c for c in candidates if c.position[1] > 0]
        rights = [c for c in candidates if c.position[1] < 0]
        for side in (lefts, rights):
            if len(side) > 1:  # prefer joints called "wheel" that are not casters
                named = [c for c in side if "wheel" in c.name.lower() and "caster" not in c.name.lower()]
                if len(named) >= 1:
                    side[:] = named
        if len(lefts) != 1 or len(rights) != 1:
            listing = ", ".join(f"{c.name} (y={c.position[1]:+.3f})" for c in candidates) or "none"
            others = ", ".join(sorted(set(revolute) - {c.name for c in candidates})) or "none"
            what = "no" if not candidates else "ambiguous"
            raise URDFError(
                f"URDF {urdf_path.name}: {what} wheel joints: need exactly one lateral-axis "
                "continuous/revolute "
                f"joint on each side; candidates: {listing}; other revolute joints: {others}. "
                "Pass wheel_joints=(LEFT, RIGHT) / --wheel-joints LEFT,RIGHT"
            )
        left, right = lefts[0], rights[0]

    # ---- wheel radius from the collision geometry attached to the wheel joints (or the override)
    radii = []
    for cand in (left, right):
        if config.wheel_radius is not None:
            radii.append(float(config.wheel_radius))
            continue
        if cand.child in stand_ins:
            raise URDFError(
                f"URDF {urdf_path.name}: the collision mesh of wheel link {cand.child!r} cannot be read, so "
                "its radius cannot be known (a stand-in box would give a wrong one): pass "
                "RobotConfig(wheel_radius=...) / --wheel-radius METRES"
            )
        pts = []
        for gobj in gmodel.geometryObjects:
            if gobj.parentJoint == cand.joint_id:
                pts.append(_transform(_se3(gobj.placement), _geom_points(gobj.geometry)))
        if not pts:
            raise URDFError(
                f"URDF {urdf_path.name}: wheel joint {cand.name!r} (link {cand.child!r}) has no collision "
                "geometry to take the wheel radius from: pass RobotConfig(wheel_radius=...) / --wheel-radius "
                "METRES"
            )
        P = np.concatenate(pts)
        axis_j = np.asarray(joint_xml[cand.name]["axis"], dtype=float)
        axis_j = axis_j / np.linalg.norm(axis_j)
        perp = P - np.outer(P @ axis_j, axis_j)
        radii.append(float(np.max(np.linalg.norm(perp, axis=1))))
    if abs(radii[0] - radii[1]) > 0.02 * max(radii):
        warnings.warn(
            f"URDF {urdf_path.name}: wheel radii differ ({radii[0]:.4f} vs {radii[1]:.4f} m); using the mean",
            stacklevel=2,
        )
    wheel_radius = float(np.mean(radii))
    track = float(np.linalg.norm(left.position - right.position))
    if wheel_radius <= 1e-4 or track <= 1e-3:
        raise URDFError(
            f"URDF {urdf_path.name}: degenerate wheels (radius {wheel_radius} m, track {track} m)"
        )
    notes: list[str] = [
        f"wheel_radius {wheel_radius:.4f} m: "
        + (
            "override" if config.wheel_radius is not None else "from the wheel collision geometry (Pinocchio)"
        ),
        f"track_width {track:.4f} m: from the wheel joint origins (Pinocchio)",
    ]
    axle = 0.5 * (left.position + right.position)
    if config.sim_sphere_wheels:
        _sphere_wheels(root, (left.child, right.child), wheel_radius)
        sim_path = _write_sim_copy(urdf_path.resolve(), root, text)
        notes.append(
            f"sim copy: wheel collision of {left.child}/{right.child} replaced by spheres of radius "
            f"{wheel_radius:.4f} m (single rolling contact; RobotConfig.sim_sphere_wheels=False keeps the "
            "URDF's)"
        )
    if np.hypot(axle[0], axle[1]) > 0.01:
        notes.append(
            f"axle midpoint is ({axle[0]:+.3f}, {axle[1]:+.3f}) m from {base_frame}; kinematics use the axle"
        )

    # ---- limits
    urdf_limits = [c.velocity_limit for c in (left, right)]
    has_urdf_limit = all(v is not None for v in urdf_limits)
    preset = published_limits(name) if config.use_presets else None
    v_max = config.v_max
    omega_max = config.omega_max
    if config.wheel_speed_max is not None:
        wheel_speed_max = float(config.wheel_speed_max)
        notes.append(f"wheel_speed_max {wheel_speed_max:.4g} rad/s: override")
        if has_urdf_limit and wheel_speed_max > float(min(urdf_limits)) * (1 + 1e-9):  # type: ignore[type-var]
            cap = float(min(urdf_limits))  # type: ignore[type-var]
            notes.append(
                f"wheel_speed_max capped from {wheel_speed_max:.4g} to {cap:.4g} rad/s by the URDF "
                f"<limit velocity> of {left.name}/{right.name} (an override can only tighten it)"
            )
            warnings.warn(f"{name}: {notes[-1]}", stacklevel=2)
            wheel_speed_max = cap
    elif has_urdf_limit:
        wheel_speed_max = float(min(urdf_limits))  # type: ignore[type-var]
        notes.append(
            f"wheel_speed_max {wheel_speed_max:.4g} rad/s: URDF <limit velocity> of {left.name}/{right.name}"
        )
    else:
        if v_max is None and omega_max is None and preset is not None:
            v_max, omega_max = preset.v_max, preset.omega_max
            notes.append(
                f"v_max {v_max:.4g} m/s: published {preset.label} limit (URDF has no wheel velocity limit)"
            )
            notes.append(
                f"omega_max {omega_max:.4g} rad/s: published {preset.label} limit "
                "(URDF has no wheel velocity limit)"
            )
        if v_max is None and omega_max is None:
            raise URDFError(
                f"URDF {urdf_path.name}: wheel joints {left.name}/{right.name} have no <limit velocity> and "
                "no override was given: pass RobotConfig(wheel_speed_max=...) (or v_max=/omega_max=; CLI: "
                "--wheel-speed-max / --v-max / --omega-max)"
            )
        need = [
            x
            for x in (
                v_max / wheel_radius if v_max is not None else None,
                omega_max * track / (2.0 * wheel_radius) if omega_max is not None else None,
            )
            if x is not None
        ]
        wheel_speed_max = float(max(need))
        notes.append(
            f"wheel_speed_max {wheel_speed_max:.4g} rad/s: derived so that v_max and omega_max are each "
            "reachable (URDF has no wheel velocity limit)"
        )
    v_wheel = wheel_radius * wheel_speed_max
    omega_wheel = 2.0 * wheel_radius * wheel_speed_max / track
    if v_max is None:
        v_max = v_wheel
        notes.append(f"v_max {v_max:.4g} m/s = wheel_radius * wheel_speed_max")
    elif not any(n.startswith("v_max") for n in notes):
        notes.append(f"v_max {v_max:.4g} m/s: override")
    if omega_max is None:
        omega_max = omega_wheel
        notes.append(f"omega_max {omega_max:.4g} rad/s = 2 * wheel_radius * wheel_speed_max / track_width")
    elif not any(n.startswith("omega_max") for n in notes):
        notes.append(f"omega_max {omega_max:.4g} rad/s: override")
    if v_max > v_wheel * (1 + 1e-9):
        notes.append(f"v_max capped from {v_max:.4g} to {v_wheel:.4g} m/s by the wheel speed limit")
        warnings.warn(f"{name}: {notes[-1]}", stacklevel=2)
        v_max = v_wheel
    if omega_max > omega_wheel * (1 + 1e-9):
        notes.append(
            f"omega_max capped from {omega_max:.4g} to {omega_wheel:.4g} rad/s by the wheel speed limit"
        )
        warnings.warn(f"{name}: {notes[-1]}", stacklevel=2)
        omega_max = omega_wheel
    alpha_max = config.alpha_max if config.alpha_max is not None else 2.0 * config.a_max / track
    jerk_omega_max = (
        config.jerk_omega_max if config.jerk_omega_max is not None else 2.0 * config.j_max / track
    )
    notes.append(
        f"a_max {config.a_max:g} m/s^2, j_max {config.j_max:g} m/s^3: RobotConfig "
        "(a URDF carries no such limits)"
    )
    notes.append(
        f"alpha_max {alpha_max:.4g} rad/s^2, jerk_omega_max {jerk_omega_max:.4g} rad/s^3: "
        + (
            "RobotConfig"
            if config.alpha_max is not None and config.jerk_omega_max is not None
            else "2 * a_max / track_width and 2 * j_max / track_width unless set in RobotConfig"
        )
    )
    problem = wheel_limits_problem(
        min(wheel_speed_max, v_max / wheel_radius, omega_max * track / (2.0 * wheel_radius)),
        min(config.a_max / wheel_radius, alpha_max * track / (2.0 * wheel_radius)),
        min(config.j_max / wheel_radius, jerk_omega_max * track / (2.0 * wheel_radius)),
    )
    if problem is not None:
        raise ConfigError(f"{name}: the limiter cannot honour these limits: {problem}")
    efforts = [c.effort_limit for c in (left, right)]
    effort = float(min(efforts)) if all(e is not None for e in efforts) else None  # type: ignore[type-var]

    # ---- camera
    all_frames = [f.name for f in model.frames]
    camera_is_virtual = False
    if config.camera_frame is not None:
        if not model.existFrame(config.camera_frame):
            near = [f for f in all_frames if "camera" in f.lower() or "optical" in f.lower()]
            raise URDFError(
                f"URDF {urdf_path.name}: camera frame {config.camera_frame!r} not found "
                f"(camera-like frames: {', '.join(near) or 'none'})"
            )
        camera_frame = config.camera_frame
    else:
        optical = [f for f in body_frames if f.endswith("optical_frame")]
        if len(optical) > 1:
            preferred = [f for f in optical if "rgb" in f.lower() or "color" in f.lower()]
            optical = preferred if len(preferred) == 1 else optical
        if len(optical) > 1:
            raise URDFError(
                f"URDF {urdf_path.name}: ambiguous camera frame, candidates: {', '.join(optical)}; "
                "pass camera_frame= / --camera-frame NAME"
            )
        if optical:
            camera_frame = optical[0]
        else:
            cams = [f for f in body_frames if "camera" in f.lower()]
            camera_frame = cams[0] if len(cams) == 1 else ""
    if camera_frame:
        T_base_frame = T_base_world @ _se3(data.oMf[model.getFrameId(camera_frame)])
        T_base_camera = T_base_frame.copy()
        if "optical" not in camera_frame.lower():
            T_base_camera[:3, :3] = T_base_frame[:3, :3] @ R_BODY_OPTICAL
            notes.append(
                f"camera {camera_frame!r} taken as a body-style frame (x forward) and rotated to optical"
            )
        notes.append(f"camera: frame {camera_frame!r}, {T_base_camera[2, 3]:.3f} m above {base_frame}")
    else:
        top = 0.0
        for gobj in gmodel.geometryObjects:
            T = T_base_world @ _se3(data.oMi[gobj.parentJoint]) @ _se3(gobj.placement)
            top = max(top, float(_transform(T, _geom_points(gobj.geometry))[:, 2].max()))
        camera_frame = "virtual_camera_optical_frame"
        camera_is_virtual = True
        T_base_camera = np.eye(4)
        T_base_camera[:3, :3] = R_BODY_OPTICAL
        T_base_camera[:3, 3] = [axle[0], 0.0, top + 0.02]
        msg = (
            f"URDF {urdf_path.name} has no camera frame: using a virtual camera {top + 0.02:.3f} m up, "
            "facing +x"
        )
        warnings.warn(msg, stacklevel=2)
        notes.append(msg)

    # ---- footprint and mass
    radius = 0.0
    for gobj in gmodel.geometryObjects:
        T = T_base_world @ _se3(data.oMi[gobj.parentJoint]) @ _se3(gobj.placement)
        P = _transform(T, _geom_points(gobj.geometry))
        radius = max(radius, float(np.max(np.hypot(P[:, 0], P[:, 1]))))
    mass = float(sum(inert.mass for inert in model.inertias))

    intrinsics = CameraIntrinsics.from_hfov(
        config.image_width, config.image_height, config.camera_hfov_deg, config.depth_near, config.depth_far
    )
    sign = (float(np.sign(left.axis[1]) or 1.0), float(np.sign(right.axis[1]) or 1.0))
    return RobotSpec(
        name=name,
        urdf_path=Path(urdf) if urdf is not None else urdf_path,
        sim_urdf_path=sim_path,
        wheel_joints=(left.name, right.name),
        wheel_radius=wheel_radius,
        track_width=track,
        wheel_speed_max=wheel_speed_max,
        v_max=float(v_max),
        omega_max=float(omega_max),
        a_max=float(config.a_max),
        alpha_max=float(alpha_max),
        j_max=float(config.j_max),
        jerk_omega_max=float(jerk_omega_max),
        camera_frame=camera_frame,
        T_base_camera=T_base_camera,
        intrinsics=intrinsics,
        footprint_radius=radius,
        limit_notes=tuple(mesh_notes + notes),
        base_frame=base_frame,
        root_link=root_link,
        T_root_base=T_root_base,
        wheel_axis_signs=sign,
        wheel_effort_max=effort,
        axle_offset=(float(axle[0]), float(axle[1])),
        mass=mass,
        wheel_links=(left.child, right.child),
        mesh_warnings=tuple(mesh_notes),
        camera_is_virtual=camera_is_virtual,
        config=config,
    )
