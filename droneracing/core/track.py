"""Race tracks: gates as data, loaded from YAML files into a :class:`Track` pytree.

A gate is a square opening of side ``size`` whose frame has x along the traversal direction
(the gate normal), y to the left and z up (see :mod:`droneracing.core.vecmath`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import yaml
from flax import struct
from jax import Array

from droneracing.core.files import read_document
from droneracing.core.validation import InputError, short

TRACK_DIR = Path(__file__).parent / "track_data"
DEFAULT_GATE_SIZE = 1.6  # m, square inner opening (see track_data/*.yaml)
DEFAULT_FRAME_WIDTH = 0.3  # m, width of the frame around the opening (a track file's 'frame_width')
DEFAULT_FRAME_DEPTH = 0.1  # m, thickness of the frame along the gate normal (a track file's 'frame_depth')
MAX_FRAME = 10.0  # m, largest frame width or depth accepted
MAX_COORD = 1e5  # m, largest gate or start coordinate accepted (float32 still resolves 1 cm there)
MAX_GATE_SIZE = 100.0  # m, largest gate side accepted


class TrackError(InputError):
    """A track file or track definition is invalid; the message names file, gate and field."""


@struct.dataclass
class Track:
    """Gates of a race track. Arrays have a leading gate axis G."""

    pos: Array  # (G, 3) world frame, m: centre of each gate opening
    rot: Array  # (G, 3, 3) gate frame axes as columns; column 0 is the traversal direction
    size: Array  # (G,) m, side of the square opening
    start_pos: Array  # (3,) world frame, m: where a race starts, at rest and level
    start_yaw: Array  # () rad, heading at the start
    closed: bool = struct.field(pytree_node=False, default=True)  # the last gate leads to the first
    count: Array | None = None  # () int, gates in use when padded (:func:`pad_track`); None: all G
    frame_width: float = struct.field(pytree_node=False, default=DEFAULT_FRAME_WIDTH)  # m, frame around the opening
    frame_depth: float = struct.field(pytree_node=False, default=DEFAULT_FRAME_DEPTH)  # m, frame along the normal

    @property
    def num_gates(self) -> int | Array:
        """Gates of the course: an int, or for a padded track the () array ``count``."""
        return self.pos.shape[0] if self.count is None else self.count

    @property
    def capacity(self) -> int:
        """G, the length of the gate arrays (padding included)."""
        return self.pos.shape[0]

    @property
    def normal(self) -> Array:
        """(G, 3) unit traversal directions."""
        return self.rot[..., :, 0]


def _yaw_rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _quat_rot(q) -> np.ndarray:
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def make_track(pos, yaw=None, *, rot=None, size=DEFAULT_GATE_SIZE, start_pos=None, start_yaw=None,
               closed: bool = True, frame_width: float = DEFAULT_FRAME_WIDTH,
               frame_depth: float = DEFAULT_FRAME_DEPTH, source: str = "track") -> Track:
    """Build and validate a Track from gate centres and headings (rad) or rotation matrices.

    A gate whose opening reaches below the ground (z = 0) cannot be flown and is refused."""
    pos = np.asarray(pos, float)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise TrackError(f"{source}: gate positions must be a list of [x, y, z], got shape {pos.shape}")
    g = pos.shape[0]
    if g < 2:
        raise TrackError(f"{source}: a track needs at least two gates, got {g}")
    if rot is None:
        yaw = np.broadcast_to(np.asarray(yaw, float), (g,))
        rot = np.stack([_yaw_rot(y) for y in yaw])
    rot = np.asarray(rot, float)
    size = np.broadcast_to(np.asarray(size, float), (g,)).copy()
    for i in range(g):
        if not np.all(np.abs(pos[i]) <= MAX_COORD):
            raise TrackError(f"{source}: gate {i + 1} field 'position' must be finite and within "
                             f"{MAX_COORD:g} m of the origin, got {short(pos[i].tolist())}")
        if not np.all(np.isfinite(rot[i])):
            raise TrackError(f"{source}: gate {i + 1} orientation is not finite")
        if not 0 < size[i] <= MAX_GATE_SIZE:
            raise TrackError(f"{source}: gate {i + 1} field 'size' must be a number in (0, {MAX_GATE_SIZE:g}] m, "
                             f"got {size[i]}")
        lowest = pos[i, 2] - 0.5 * size[i] * (abs(rot[i][2, 1]) + abs(rot[i][2, 2]))
        if lowest < 0.0:
            raise TrackError(f"{source}: gate {i + 1} field 'position' puts its opening {-lowest:.3f} m under the "
                             f"ground (z = 0), got {short(pos[i].tolist())}")
    for name, value in (("frame_width", frame_width), ("frame_depth", frame_depth)):
        if not 0.0 <= value <= MAX_FRAME:
            raise TrackError(f"{source}: field '{name}' must be a number in [0, {MAX_FRAME:g}] m, got {value}")
    for i in range(g):
        for j in range(i + 1, g):
            d = float(np.linalg.norm(pos[i] - pos[j]))
            if d < max(size[i], size[j]) and not same_frame(pos[i], rot[i], size[i], pos[j], rot[j], size[j]):
                raise TrackError(
                    f"{source}: gates {i + 1} and {j + 1} are {d:.3f} m apart, closer than their "
                    f"size {max(size[i], size[j]):.3f} m, and are not one gate passed twice (field 'position')")
    if start_pos is None:
        start_pos = pos[-1] if closed else pos[0] - 2.0 * rot[0][:, 0]
    start_pos = np.asarray(start_pos, float)
    if start_pos.shape != (3,) or not np.all(np.abs(start_pos) <= MAX_COORD):
        raise TrackError(f"{source}: field 'start.position' must be three numbers within {MAX_COORD:g} m of the "
                         f"origin, got {short(start_pos.tolist())}")
    if start_yaw is None:
        d = pos[0] - start_pos
        start_yaw = math.atan2(d[1], d[0]) if np.linalg.norm(d[:2]) > 1e-6 else 0.0
    def f32(v):
        return jnp.asarray(v, jnp.float32)
    return Track(pos=f32(pos), rot=f32(rot), size=f32(size), start_pos=f32(start_pos),
                 start_yaw=f32(start_yaw), closed=bool(closed), frame_width=float(frame_width),
                 frame_depth=float(frame_depth))


def same_frame(p0, r0, s0, p1, r1, s1, tol: float = 0.01) -> bool:
    """Whether two gates are one physical gate: the same centre and size (within ``tol`` m) and the
    same plane, traversed either way (a course may pass a gate twice, as multi-lap open courses and
    out-and-back layouts do)."""
    n0, n1 = np.asarray(r0, float)[:, 0], np.asarray(r1, float)[:, 0]
    return bool(np.linalg.norm(np.asarray(p0, float) - np.asarray(p1, float)) <= tol and abs(s0 - s1) <= tol
                and abs(abs(float(n0 @ n1)) - 1.0) <= 1e-4)


def pad_track(track: Track, capacity: int) -> Track:
    """The track with its gate arrays padded to ``capacity`` and ``count`` set to its gate count.

    Padding repeats the last gate, so that the extent of the course and every collision test are
    those of the real gates; the environment never targets or observes a gate at index >= count.
    """
    n = int(track.num_gates)
    if capacity < n:
        raise ValueError(f"cannot pad a track of {n} gates to {capacity}")
    real = unpad_track(track)
    idx = np.minimum(np.arange(capacity), n - 1)
    return real.replace(pos=real.pos[idx], rot=real.rot[idx], size=real.size[idx], count=jnp.int32(n))


def unpad_track(track: Track) -> Track:
    """A padded track's real gates as an ordinary Track (count None); a no-op on one."""
    if track.count is None:
        return track
    n = int(track.count)
    return track.replace(pos=track.pos[:n], rot=track.rot[:n], size=track.size[:n], count=None)


def stack_tracks(tracks: list[Track], capacity: int | None = None) -> Track:
    """Tracks of one kind (all closed or all open) padded to one capacity and stacked on a leading axis."""
    if len({t.closed for t in tracks}) != 1:
        raise ValueError("stack_tracks: the tracks must be all closed or all open")
    capacity = capacity or max(int(t.num_gates) for t in tracks)
    padded = [pad_track(t, capacity) for t in tracks]
    return jax.tree.map(lambda *x: jnp.stack(x), *padded)


def _vector(value: Any, n: int, where: str) -> list[float]:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise TrackError(f"{where} must be a list of {n} numbers, got {short(value)}")
    try:
        if any(isinstance(v, bool) for v in value):
            raise TypeError
        out = [float(v) for v in value]
    except (TypeError, ValueError, OverflowError):
        raise TrackError(f"{where} must be a list of {n} numbers, got {short(value)}") from None
    if not all(math.isfinite(v) for v in out):
        raise TrackError(f"{where} is not finite: {short(value)}")
    return out


def _quaternion(value: Any, where: str) -> list[float]:
    q = _vector(value, 4, where)
    scale = max(abs(v) for v in q)
    if not scale > 1e-9:
        raise TrackError(f"{where} must be a non-zero quaternion [w, x, y, z], got {short(value)}")
    return [v / scale for v in q]  # so that the norm cannot overflow


def _matrix(value: Any, where: str) -> np.ndarray:
    """A rotation matrix given as three rows (the gate's axes as columns): orthonormal, right-handed."""
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise TrackError(f"{where} must be three rows of three numbers, got {short(value)}")
    m = np.array([_vector(row, 3, where) for row in value])
    if not np.allclose(m @ m.T, np.eye(3), atol=1e-5) or np.linalg.det(m) < 0:
        raise TrackError(f"{where} must be a rotation (orthonormal, determinant 1), got {short(value)}")
    return m


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool):
        raise TrackError(f"{where} must be a number, got {short(value)}")
    try:
        out = float(value)
    except (TypeError, ValueError, OverflowError):
        raise TrackError(f"{where} must be a number, got {short(value)}") from None
    if not math.isfinite(out):
        raise TrackError(f"{where} is not finite: {short(value)}")
    return out


def parse_track(data: dict, source: str = "track", traversal_axis: str = "-x") -> tuple[Track, dict]:
    """Track and its metadata from a parsed YAML mapping, in our format or Flightmare's."""
    if not isinstance(data, dict):
        raise TrackError(f"{source}: expected a mapping at the top level, got {type(data).__name__}")
    if "start_pos" in data or (isinstance(data.get("gates"), dict)
                               and any(str(k).startswith("Gate") for k in data["gates"])):
        return _parse_flightmare(data, source, traversal_axis)
    if "gates" not in data:
        raise TrackError(f"{source}: missing field 'gates'")
    gates = data["gates"]
    if not isinstance(gates, list):
        raise TrackError(f"{source}: field 'gates' must be a list, got {type(gates).__name__}")
    default_size = _number(data.get("gate_size", DEFAULT_GATE_SIZE), f"{source}: field 'gate_size'")
    pos, rot, size = [], [], []
    for i, gate in enumerate(gates):
        where = f"{source}: gate {i + 1}" + (f" ({' '.join(str(gate['name']).split())[:30]})"
                                             if isinstance(gate, dict) and "name" in gate else "")
        if not isinstance(gate, dict):
            raise TrackError(f"{where} must be a mapping, got {short(gate)}")
        if "position" not in gate:
            raise TrackError(f"{where}: missing field 'position'")
        pos.append(_vector(gate["position"], 3, f"{where}: field 'position'"))
        if "rotation_matrix" in gate:
            rot.append(_matrix(gate["rotation_matrix"], f"{where}: field 'rotation_matrix'"))
        elif "quaternion" in gate:
            rot.append(_quat_rot(_quaternion(gate["quaternion"], f"{where}: field 'quaternion'")))
        elif "yaw_deg" in gate:
            rot.append(_yaw_rot(math.radians(_number(gate["yaw_deg"], f"{where}: field 'yaw_deg'"))))
        else:
            raise TrackError(f"{where}: missing field 'yaw_deg' (or 'quaternion')")
        size.append(_number(gate.get("size", default_size), f"{where}: field 'size'"))
    start = data.get("start", {}) or {}
    if not isinstance(start, dict):
        raise TrackError(f"{source}: field 'start' must be a mapping with 'position' and/or 'yaw_deg', "
                         f"got {short(start)}")
    closed = data.get("closed", True)
    if not isinstance(closed, bool):
        raise TrackError(f"{source}: field 'closed' must be true or false, got {short(closed)}")
    frame = {k: _number(data[k], f"{source}: field '{k}'") for k in ("frame_width", "frame_depth") if k in data}
    meta = {k: v for k, v in data.items() if k not in ("gates", "start", "frame_width", "frame_depth")}
    if "thrust_to_weight" in meta:
        twr = _number(meta["thrust_to_weight"], f"{source}: field 'thrust_to_weight'")
        if not twr > 1.0:
            raise TrackError(f"{source}: field 'thrust_to_weight' must be a number > 1 (the quadrotor must be "
                             f"able to hover), got {short(meta['thrust_to_weight'])}")
        meta["thrust_to_weight"] = twr
    start_pos = _vector(start["position"], 3, f"{source}: field 'start.position'") if "position" in start else None
    start_yaw = math.radians(_number(start["yaw_deg"],
                                     f"{source}: field 'start.yaw_deg'")) if "yaw_deg" in start else None
    track = make_track(pos, rot=np.array(rot) if rot else None, size=size, start_pos=start_pos,
                       start_yaw=start_yaw, closed=closed, source=source, **frame)
    return track, meta


_AXES = {"x": (0, 1.0), "-x": (0, -1.0), "y": (1, 1.0), "-y": (1, -1.0)}


def _parse_flightmare(data: dict, source: str, traversal_axis: str) -> tuple[Track, dict]:
    """The Flightmare / agile_flight layout: start_pos, gates: {GateN: {position, rotation, scale}}."""
    if traversal_axis not in _AXES:
        raise TrackError(f"{source}: traversal axis must be one of {sorted(_AXES)}, got {traversal_axis!r}")
    axis, sign = _AXES[traversal_axis]
    gates = data.get("gates")
    if not isinstance(gates, dict) or not gates:
        raise TrackError(f"{source}: field 'gates' must map GateN to {{position, rotation}}")
    names = sorted(gates, key=lambda k: int("".join(c for c in str(k) if c in "0123456789") or 0))
    pos, rot, size = [], [], []
    for i, name in enumerate(names):
        gate, where = gates[name], f"{source}: gate {i + 1} ({name})"
        if not isinstance(gate, dict) or "position" not in gate:
            raise TrackError(f"{where}: missing field 'position'")
        pos.append(_vector(gate["position"], 3, f"{where}: field 'position'"))
        if "rotation" not in gate:
            raise TrackError(f"{where}: missing field 'rotation'")
        r = _quat_rot(_quaternion(gate["rotation"], f"{where}: field 'rotation'"))
        normal = sign * r[:, axis]
        yaw = math.atan2(normal[1], normal[0])
        # Re-derive an upright-consistent frame from the traversal direction and the gate's up axis.
        up = r[:, 2] - np.dot(r[:, 2], normal) * normal
        up = up / np.linalg.norm(up) if np.linalg.norm(up) > 1e-6 else np.array([0.0, 0.0, 1.0])
        rot.append(np.stack([normal, np.cross(up, normal), up], axis=1) if abs(normal[2]) > 1e-6 else _yaw_rot(yaw))
        size.append(DEFAULT_GATE_SIZE)  # Flightmare's "scale" is of its mesh, not the opening
    start = _vector(data["start_pos"], 3, f"{source}: field 'start_pos'") if "start_pos" in data else None
    track = make_track(pos, rot=np.array(rot), size=size, start_pos=start, closed=True, source=source)
    return track, {"format": "flightmare"}


def load_track(path: str | Path, traversal_axis: str = "-x") -> tuple[Track, dict]:
    """Load a track file (our YAML format or Flightmare's); returns the track and its metadata."""
    data = read_document(path, "no such track file", error=TrackError)
    return parse_track(data, str(path), traversal_axis)


def builtin_tracks() -> list[str]:
    """Names of the built-in tracks."""
    return sorted(p.stem for p in TRACK_DIR.glob("*.yaml"))


def get_track(name_or_path: str, traversal_axis: str = "-x") -> tuple[Track, dict]:
    """A built-in track by name, or a track file by path."""
    if name_or_path in builtin_tracks():
        return load_track(TRACK_DIR / f"{name_or_path}.yaml")
    if Path(name_or_path).suffix in (".yaml", ".yml") or Path(name_or_path).exists():
        return load_track(name_or_path, traversal_axis)
    raise TrackError(f"unknown track {name_or_path!r}: built-in tracks are {', '.join(builtin_tracks())}, "
                     "or give the path of a .yaml track file")


def track_name(name_or_path: str, meta: dict | None = None) -> str:
    """The name results are keyed by: the ``name`` a track's file gives (``meta``, or read from it),
    else the file's stem; a built-in track's name is its own."""
    if meta is None:
        try:
            meta = get_track(name_or_path)[1]
        except InputError:  # a file since moved or removed: its stem
            meta = {}
    return str(meta.get("name", Path(name_or_path).stem))


def track_length(track: Track) -> float:
    """Length (m) of the polyline through the gate centres (closing segment included if closed)."""
    pos = np.asarray(track.pos)
    pts = np.concatenate([pos, pos[:1]]) if track.closed else np.concatenate([np.asarray(track.start_pos)[None], pos])
    return float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))


def course_length(track: Track) -> Array:
    """() length (m) of the polyline through the gate centres, in JAX (jit- and vmap-able; padded
    tracks count their real gates); :func:`track_length` on the host."""
    pos = track.pos
    nxt = jnp.concatenate([pos[1:], pos[:1]]) if track.closed else pos[1:]
    seg = jnp.linalg.norm(nxt - pos[: nxt.shape[0]], axis=-1)
    n = track.num_gates
    last = (jnp.arange(seg.shape[0]) < (n if track.closed else n - 1))
    if track.closed and track.count is not None:  # the closing segment runs from gate n to gate 1
        seg = jnp.where(jnp.arange(seg.shape[0]) == n - 1, jnp.linalg.norm(pos[0] - pos[n - 1]), seg)
    lead = 0.0 if track.closed else jnp.linalg.norm(pos[0] - track.start_pos)
    return jnp.sum(jnp.where(last, seg, 0.0)) + lead


def track_to_yaml(track: Track, name: str = "track", exact: bool = False, **meta) -> str:
    """Serialize a track (upright gates as yaw_deg, others as quaternion) to our YAML format; with
    ``exact``, every number as it is held (float32) and each gate's rotation as its matrix, so that
    the file loads back into the same arrays bit for bit (a run directory's copy)."""
    def num(v, digits):
        return float(v) if exact else round(float(v), digits)
    gates = []
    for i in range(track.num_gates):
        r = np.asarray(track.rot[i], float)
        entry = {"name": f"G{i + 1}", "position": [num(v, 4) for v in track.pos[i]]}
        if exact:
            entry["rotation_matrix"] = [[float(v) for v in row] for row in r]
        elif abs(r[2, 2] - 1.0) < 1e-6:
            entry["yaw_deg"] = round(math.degrees(math.atan2(r[1, 0], r[0, 0])), 4)
        else:
            entry["quaternion"] = [round(float(v), 6) for v in _rot_quat(r)]
        entry["size"] = num(track.size[i], 4)
        gates.append(entry)
    data = {"name": name, **meta, "closed": track.closed, "frame_width": track.frame_width,
            "frame_depth": track.frame_depth,
            "start": {"position": [num(v, 4) for v in track.start_pos],
                      "yaw_deg": num(math.degrees(float(track.start_yaw)), 4)},
            "gates": gates}
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)


def _rot_quat(r: np.ndarray) -> np.ndarray:
    w = math.sqrt(max(0.0, 1.0 + r[0, 0] + r[1, 1] + r[2, 2])) / 2.0
    if w > 1e-6:
        return np.array([w, (r[2, 1] - r[1, 2]) / (4 * w), (r[0, 2] - r[2, 0]) / (4 * w),
                         (r[1, 0] - r[0, 1]) / (4 * w)])
    i = int(np.argmax(np.diag(r)))
    j, k = (i + 1) % 3, (i + 2) % 3
    s = math.sqrt(max(0.0, 1.0 + r[i, i] - r[j, j] - r[k, k])) * 2.0
    q = np.zeros(4)
    q[0] = (r[k, j] - r[j, k]) / s
    q[1 + i], q[1 + j], q[1 + k] = s / 4, (r[j, i] + r[i, j]) / s, (r[k, i] + r[i, k]) / s
    return q
