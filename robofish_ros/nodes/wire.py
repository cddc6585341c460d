"""The numbers the loop's arrays carry, packed and unpacked in one place (no rclpy here, so bag-eval
and tests use the same functions as the nodes).

``/fish/state``: t, then the plant side ``layout.BODY_SIDE`` (x, y, psi unwrapped, u_r, v_r, r,
path length, the servo states, the tail filters and the energy integral), then the joint state the
servos measure (theta1, theta2, theta1', theta2'). ``/cpg/state``: t, then lambda, kappa,
theta1_cmd, theta2_cmd (the inputs of the period that ended at t), then the controller side
``state[CPG_SIDE_START:CPG_SIDE_END]`` (the CPG and its sensory neurons). On the wire both are
``std_msgs/Float64MultiArray`` with ``layout.data_offset`` 1 (``data[0]`` = t).
"""

from __future__ import annotations

import struct

import numpy as np

from ..core import layout


def ns_of(t: float) -> int:
    """Simulation time (s, float) -> integer nanoseconds, the key messages are matched by. (``float`` first: a
    numpy float64 (an array's element) rounds through numpy's machinery, 1.4 us against 0.27, to the same int;
    a float32 is taken as the float64 it converts to.)"""
    return int(round(float(t) * 1e9))

FISH_JOINTS = ("theta1", "theta2", "dtheta1", "dtheta2")
FISH_STATE_LEN = 1 + len(layout.BODY_SIDE) + len(FISH_JOINTS)
CPG_STATE_HEAD = ["t", "lambda", "kappa", "theta1_cmd", "theta2_cmd"]
CPG_STATE_LEN = len(CPG_STATE_HEAD) + layout.CPG_SIDE_END - layout.CPG_SIDE_START


def fish_row(S: np.ndarray, joints) -> list[float]:
    """The plant side of a state and the joint state its servos measure (theta1, theta2, theta1', theta2')."""
    return [float(S[i]) for i in layout.BODY_SIDE] + [float(j) for j in joints]


def joints_of(fish: np.ndarray) -> np.ndarray:
    """(m, 4) measured joint states (theta1, theta2, theta1', theta2') of (m, FISH_STATE_LEN) rows."""
    return np.asarray(fish, float)[:, 1 + len(layout.BODY_SIDE):FISH_STATE_LEN]


def cpg_row(S: np.ndarray, INP: np.ndarray) -> list[float]:
    return [float(INP[layout.IN_LAMBDA]), float(INP[layout.IN_KAPPA]), float(INP[layout.IN_CMD1]), float(INP[layout.IN_CMD2]),
            *S[layout.CPG_SIDE_START:layout.CPG_SIDE_END].tolist()]


_BODY_SIDE = np.array(layout.BODY_SIDE)  # (an index array made once: a list is converted on every call)


def states_from_rows(fish: np.ndarray, cpg: np.ndarray | None, direct: bool) -> tuple[np.ndarray, np.ndarray]:
    """(m, FISH_STATE_LEN) and (m, CPG_STATE_LEN) rows -> S (m, STATE_DIM), INP (m, INPUT_DIM).
    Either may be None (its side stays zero)."""
    rows = fish if fish is not None else cpg
    m = len(rows)
    S = np.zeros((m, layout.STATE_DIM))
    INP = np.zeros((m, layout.INPUT_DIM))
    INP[:, layout.IN_MODE] = layout.MODE_DIRECT if direct else layout.MODE_CPG
    INP[:, layout.IN_KAPPA] = 1.0
    if fish is not None:
        S[:, _BODY_SIDE] = np.asarray(fish, float)[:, 1:1 + len(layout.BODY_SIDE)]
    if cpg is not None:
        c = np.asarray(cpg, float)
        S[:, layout.CPG_SIDE_START:layout.CPG_SIDE_END] = c[:, len(CPG_STATE_HEAD):]
        INP[:, layout.IN_LAMBDA], INP[:, layout.IN_KAPPA] = c[:, 1], c[:, 2]
        INP[:, layout.IN_CMD1], INP[:, layout.IN_CMD2] = c[:, 3], c[:, 4]
    return S, INP


def odometry_fields(cdr: bytes) -> tuple[int, float, float, float, float, float, float, float]:
    """(stamp ns, x, y, qz, qw, vx, vy, wz) of a serialized nav_msgs/Odometry, read straight from its
    CDR bytes: rclpy's Python deserialization of an Odometry (two 36-double covariances, nested
    messages) costs ~0.17 ms, and the policy needs eight numbers of it every period."""
    if len(cdr) < 4 or cdr[1] != 1:
        raise ValueError("not a little-endian CDR message")
    b = memoryview(cdr)[4:]  # the 4-byte encapsulation header; alignment counts from here
    try:  # (struct.error is no ValueError: a message cut short would escape a reader's ValueError)
        sec, nsec = struct.unpack_from("<iI", b, 0)
        o = 8
        (n,) = struct.unpack_from("<I", b, o)          # header.frame_id
        o = ((o + 4 + n) + 3) & ~3
        (n,) = struct.unpack_from("<I", b, o)          # child_frame_id
        o = ((o + 4 + n) + 7) & ~7
        px, py, _pz, _qx, _qy, qz, qw = struct.unpack_from("<7d", b, o)
        o += 7 * 8 + 36 * 8                            # pose, its covariance
        vx, vy, _vz, _wx, _wy, wz = struct.unpack_from("<6d", b, o)
    except struct.error:
        raise ValueError(f"an Odometry cut short ({len(cdr)} bytes)") from None
    return sec * 1_000_000_000 + nsec, px, py, qz, qw, vx, vy, wz


class ArrayDimension:
    """std_msgs/MultiArrayDimension's fields, as :func:`float64_multi_array` reads them."""

    __slots__ = ("label", "size", "stride")

    def __init__(self, label: str, size: int, stride: int):
        self.label, self.size, self.stride = label, size, stride


class ArrayLayout:
    """std_msgs/MultiArrayLayout's fields: ``dim`` (a list of ArrayDimension) and ``data_offset``."""

    __slots__ = ("dim", "data_offset")

    def __init__(self, dim: list, data_offset: int):
        self.dim, self.data_offset = dim, data_offset


class ArrayMessage:
    """A std_msgs/Float64MultiArray read from its bytes: ``layout`` and ``data`` (a float64 numpy array, its
    own copy), the fields the nodes read of rclpy's message object."""

    __slots__ = ("layout", "data")

    def __init__(self, layout: ArrayLayout, data: np.ndarray):
        self.layout, self.data = layout, data


#: float64_multi_array's layouts already read, by message length: (the bytes up to the values, the dimensions as
#: (label, size, stride), data_offset, the values' count and start). A topic's messages repeat one layout, so
#: after the first the head is compared, not parsed (8.5 -> ~2 us a message); bounded against a flood of lengths.
_ARRAY_HEADS: dict[int, tuple[bytes, tuple, int, int, int]] = {}
_CACHE_MAX = 64  # the layouts each cache below (array heads, templates) keeps at most


def float64_multi_array(cdr: bytes) -> ArrayMessage:
    """A serialized std_msgs/Float64MultiArray read straight from its CDR bytes (little-endian, as rclpy and
    Fast DDS write it): rclpy's conversion builds a message object, its layout's objects and an
    array.array, about 10 us of the loop's readers' time a message, each period. ValueError, naming what is
    wrong, for bytes that are no such message (never another exception). Big-endian CDR (which rclpy would also
    read) is refused as such, as :func:`odometry_fields` refuses it: no ROS 2 middleware here writes it.

    A message of a length read before whose bytes up to its values are those of that one has the same layout
    (the parse reads nothing else of them), and is read from the cache."""
    known = _ARRAY_HEADS.get(len(cdr)) if type(cdr) is bytes else None
    if known is not None and cdr.startswith(known[0]):
        _, dims, offset, count, start = known
        layout = ArrayLayout([ArrayDimension(*d) for d in dims], offset)
        return ArrayMessage(layout, np.frombuffer(cdr, "<f8", count, start).astype(np.float64) if count else np.empty(0))
    msg, start = _read_float64_multi_array(cdr)
    if type(cdr) is bytes:
        if len(_ARRAY_HEADS) >= _CACHE_MAX:
            _ARRAY_HEADS.clear()
        _ARRAY_HEADS[len(cdr)] = (cdr[:start], tuple((d.label, d.size, d.stride) for d in msg.layout.dim),
                                  msg.layout.data_offset, len(msg.data), start)
    return msg


def _read_float64_multi_array(cdr: bytes) -> tuple[ArrayMessage, int]:
    """:func:`float64_multi_array`'s parse: the message and where its values start in ``cdr``."""
    if len(cdr) < 4 or cdr[1] != 1:
        raise ValueError("not a little-endian CDR message")
    b = memoryview(cdr)[4:]  # alignment counts from after the 4-byte encapsulation header
    try:
        (n_dim,) = struct.unpack_from("<I", b, 0)
        # each dimension takes at least 16 bytes (a length, its label's NUL padded to 4, size, stride) and a data
        # offset and a count follow them: a count past that is refused before a list of that many is begun
        if n_dim > max(0, len(b) - 12) // 16:
            raise ValueError(f"{n_dim} dimensions do not fit in {len(cdr)} bytes")
        o, dims = 4, []
        for _ in range(n_dim):
            (n,) = struct.unpack_from("<I", b, o)
            if n == 0 or o + 4 + n > len(b) or b[o + 3 + n] != 0:
                raise ValueError("a dimension label that is no NUL-terminated string")
            label = bytes(b[o + 4:o + 3 + n]).decode("utf-8")
            o = (o + 4 + n + 3) & ~3
            size, stride = struct.unpack_from("<II", b, o)
            dims.append(ArrayDimension(label, size, stride))
            o += 8
        offset, count = struct.unpack_from("<II", b, o)
    except struct.error:
        raise ValueError(f"a Float64MultiArray cut short ({len(cdr)} bytes)") from None
    layout = ArrayLayout(dims, offset)
    if count == 0:
        return ArrayMessage(layout, np.empty(0)), len(cdr)
    o = (o + 8 + 7) & ~7  # the doubles start 8-aligned
    if o + 8 * count > len(b):
        raise ValueError(f"{count} values do not fit in {len(cdr)} bytes")
    return ArrayMessage(layout, np.frombuffer(b, "<f8", count, o).astype(np.float64)), 4 + o


class CdrWriter:
    """Little-endian CDR (the encapsulation rclpy and Fast DDS use), field by field: what a node sends
    every period is written here in a few microseconds, where rclpy's conversion of the message object
    takes tens (an Odometry ~60 us). Alignment counts from after the 4-byte encapsulation."""

    __slots__ = ("b",)

    def __init__(self):
        self.b = bytearray(b"\0\x01\0\0")

    def _align(self, n: int) -> None:
        self.b += bytes(-(len(self.b) - 4) % n)

    def stamp(self, ns: int) -> "CdrWriter":
        """builtin_interfaces/Time of ``ns`` nanoseconds."""
        self._align(4)
        self.b += struct.pack("<iI", ns // 1_000_000_000, ns % 1_000_000_000)
        return self

    def u32(self, *values) -> "CdrWriter":
        """Unsigned 32-bit integers in a row (fields, or a sequence's length)."""
        self._align(4)
        self.b += struct.pack(f"<{len(values)}I", *values)
        return self

    def string(self, text: str) -> "CdrWriter":
        data = text.encode() + b"\0"
        self.u32(len(data))
        self.b += data
        return self

    def strings(self, texts) -> "CdrWriter":
        self.u32(len(texts))
        for t in texts:
            self.string(t)
        return self

    def f64(self, *values) -> "CdrWriter":
        """Doubles in a row (fields, or a fixed-size array)."""
        self._align(8)
        self.b += struct.pack(f"<{len(values)}d", *values)
        return self

    def f64_seq(self, values) -> "CdrWriter":
        self.u32(len(values))
        if len(values):
            self.f64(*values)
        return self

    def octet(self, value: int) -> "CdrWriter":
        """One byte (a ``byte`` or ``uint8`` field: no alignment)."""
        self.b.append(value)
        return self

    def i32(self, *values) -> "CdrWriter":
        self._align(4)
        self.b += struct.pack(f"<{len(values)}i", *values)
        return self

    def boolean(self, value: bool) -> "CdrWriter":
        self.b.append(1 if value else 0)
        return self

    def f64_array(self, values: np.ndarray) -> "CdrWriter":
        """A float64 array's values in a row (C order), as :meth:`f64` writes them, without a Python float each."""
        self._align(8)
        self.b += np.ascontiguousarray(values, "<f8").tobytes()
        return self

    def f32(self, *values) -> "CdrWriter":
        self._align(4)
        self.b += struct.pack(f"<{len(values)}f", *values)
        return self

    def f32_seq(self, values) -> "CdrWriter":
        self.u32(len(values))
        self.b += np.asarray(values, "<f4").tobytes()
        return self

    def result(self) -> bytes:
        return bytes(self.b)


class CdrTemplate:
    """A message of one layout (its strings and sequence lengths fixed) as CDR: the fixed bytes written once,
    the numbers packed into them per message with one ``struct`` call a run of fields. :class:`CdrWriter`
    writes field by field (an Odometry ~20 us, a JointState ~26 us); a template packs the same bytes in a
    few (``test_wire.py`` holds each to CdrWriter's and to rclpy's). ``zeros(n)`` stands for n zero bytes
    (an all-zero covariance); ``raw(n)`` for n bytes the caller passes as they are (a float32 array's)."""

    __slots__ = ("_parts", "_fmt", "_off", "_args")

    def __init__(self):
        self._parts: list = [b"\0\x01\0\0"]  # bytes, (struct, its argument count), or "raw"
        self._fmt, self._off, self._args = "", 0, 0

    def _align(self, n: int) -> None:
        pad = -self._off % n
        if pad:
            self._fmt += f"{pad}x"
            self._off += pad

    def _field(self, code: str, size: int, n: int, align: int) -> "CdrTemplate":
        if n == 0:  # an empty sequence's values: nothing, not even its alignment (as CdrWriter.f64_seq)
            return self
        self._align(align)
        self._fmt += f"{n}{code}"
        self._off += size * n
        self._args += n
        return self

    def _fixed(self, data: bytes) -> None:
        self._flush()
        self._parts.append(data)
        self._off += len(data)

    def _flush(self) -> None:
        if self._fmt:
            self._parts.append((struct.Struct("<" + self._fmt), self._args))
        self._fmt, self._args = "", 0

    def stamp(self) -> "CdrTemplate":
        """builtin_interfaces/Time: two arguments, sec and nanosec."""
        return self._field("i", 4, 1, 4)._field("I", 4, 1, 4)

    def string(self, text: str) -> "CdrTemplate":
        self._align(4)
        data = text.encode() + b"\0"
        self._fixed(struct.pack("<I", len(data)) + data)
        return self

    def strings(self, texts) -> "CdrTemplate":
        self.length(len(texts))
        for t in texts:
            self.string(t)
        return self

    def length(self, n: int) -> "CdrTemplate":
        """A fixed u32 (a sequence's length)."""
        self._align(4)
        self._fixed(struct.pack("<I", n))
        return self

    def f64(self, n: int) -> "CdrTemplate":
        return self._field("d", 8, n, 8)

    def f32(self, n: int) -> "CdrTemplate":
        return self._field("f", 4, n, 4)

    def zeros(self, n_bytes: int, align: int = 8) -> "CdrTemplate":
        self._align(align)
        self._fmt += f"{n_bytes}x"
        self._off += n_bytes
        return self

    def raw(self, n_bytes: int, align: int = 4) -> "CdrTemplate":
        self._align(align)
        self._flush()
        self._parts.append("raw")
        self._off += n_bytes
        return self

    def compile(self) -> tuple:
        self._flush()
        return tuple(self._parts)


def pack_template(parts: tuple, *args) -> bytes:
    """A compiled :class:`CdrTemplate` filled: ``args`` its numbers in order (a ``raw`` part takes one bytes)."""
    out, i = [], 0
    for p in parts:
        if type(p) is bytes:
            out.append(p)
        elif p == "raw":
            out.append(args[i])
            i += 1
        else:
            st, n = p
            out.append(st.pack(*args[i:i + n]))
            i += n
    return b"".join(out)


_TEMPLATES: dict[tuple, tuple] = {}


def _template(key: tuple, build) -> tuple:
    """The compiled template of ``key`` (built by ``build()`` the first time), at most _CACHE_MAX of them."""
    t = _TEMPLATES.get(key)
    if t is None:
        if len(_TEMPLATES) >= _CACHE_MAX:
            _TEMPLATES.clear()
        t = _TEMPLATES[key] = build().compile()
    return t


_TIMED_HEADS: dict[tuple, bytes] = {}


def timed_array_cdr(t: float, values, dims) -> bytes:
    """``common.timed_array``'s std_msgs/Float64MultiArray as CDR bytes, which ``Publisher.publish``
    sends as they are (rclpy's conversion of the message object cost ~14 us of ~24 for 40 values):
    the layout's dimensions (label, size, row-major stride) and data_offset 1, written once per
    ``dims``, then t and ``values``. rclpy's serialiser leaves padding bytes unset, this one zeros."""
    key = tuple(dims)
    head = _TIMED_HEADS.get(key)
    if head is None:
        w = CdrWriter().u32(len(key))
        stride = int(np.prod([size for _, size in key]))  # 1 for no dimensions
        for label, size in key:
            w.string(label).u32(size, stride)
            stride //= size
        head = _TIMED_HEADS[key] = w.u32(1).result()
    data = np.empty(1 + len(values))
    data[0] = t
    data[1:] = values
    # the data's length (4-aligned after the head), then padding to 8 for the doubles
    return head + struct.pack("<I", len(data)) + bytes(-len(head) % 8) + data.tobytes()


def odometry_cdr(stamp_ns: int, frame: str, child: str, x: float, y: float, qz: float, qw: float, vx: float,
                 vy: float, wz: float) -> bytes:
    """A nav_msgs/Odometry in the plane (z, roll and pitch zero, covariances zero) as CDR bytes: the
    message :func:`odometry_fields` reads."""
    t = _template(("odometry", frame, child),
                  lambda: CdrTemplate().stamp().string(frame).string(child).f64(7).zeros(36 * 8).f64(6).zeros(36 * 8))
    return pack_template(t, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000, x, y, 0.0, 0.0, 0.0, qz, qw,
                         vx, vy, 0.0, 0.0, 0.0, wz)


def clock_cdr(ns: int) -> bytes:
    """A rosgraph_msgs/Clock (its one builtin_interfaces/Time) of ``ns`` nanoseconds."""
    return CdrWriter().stamp(ns).result()


def diagnostic_array_cdr(stamp_ns: int, level: int, name: str, message: str, hardware_id: str, values) -> bytes:
    """A diagnostic_msgs/DiagnosticArray of one DiagnosticStatus (``values``: its (key, value) pairs), an empty
    frame_id: a node's counters on /diagnostics."""
    w = CdrWriter().stamp(stamp_ns).string("").u32(1).octet(level).string(name).string(message).string(hardware_id)
    w.u32(len(values))
    for key, value in values:
        w.string(key).string(value)
    return w.result()


def twist_stamped_cdr(stamp_ns: int, frame: str, vx: float, vy: float) -> bytes:
    """A geometry_msgs/TwistStamped of a velocity in the plane (the water's: z and the angular part zero)."""
    t = _template(("twist_stamped", frame), lambda: CdrTemplate().stamp().string(frame).f64(2).zeros(4 * 8))
    return pack_template(t, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000, vx, vy)


def joint_state_cdr(stamp_ns: int, frame: str, names, position, velocity) -> bytes:
    """A sensor_msgs/JointState (no efforts) as CDR bytes."""
    n, m = len(position), len(velocity)
    t = _template(("joint_state", frame, tuple(names), n, m),
                  lambda: CdrTemplate().stamp().string(frame).strings(names).length(n).f64(n).length(m).f64(m).length(0))
    return pack_template(t, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000, *position, *velocity)


def laser_scan_cdr(stamp_ns: int, frame: str, angle_min: float, angle_max: float, angle_increment: float,
                   range_min: float, range_max: float, ranges) -> bytes:
    """A sensor_msgs/LaserScan (time and scan increments zero, no intensities) as CDR bytes; the ranges
    rounded to float32 as the message holds them."""
    data = np.asarray(ranges, "<f4").tobytes()
    n = len(data) // 4
    t = _template(("laser_scan", frame, n),
                  lambda: CdrTemplate().stamp().string(frame).f32(7).length(n).raw(4 * n).length(0))
    return pack_template(t, stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000, angle_min, angle_max,
                         angle_increment, 0.0, 0.0, range_min, range_max, data)


def marker_cdr(w: CdrWriter, stamp_ns: int, frame: str, ns: str, marker_id: int, kind: int, action: int, pose,
               scale, color, points: np.ndarray | None = None) -> CdrWriter:
    """One visualization_msgs/Marker into w: header, ns, id, type, action, pose (x, y, z, qx, qy, qz, qw),
    scale (3), color (r, g, b, a), points (n, 3) or none; everything else empty or zero (no lifetime, no
    per-point colours, no texture, no text, no mesh), as a Marker made with those fields holds it."""
    w.stamp(stamp_ns).string(frame).string(ns).i32(marker_id, kind, action).f64(*pose).f64(*scale).f32(*color)
    w.i32(0).u32(0).boolean(False)  # lifetime, frame_locked
    n = 0 if points is None else len(points)
    w.u32(n)
    if n:
        w.f64_array(points)
    w.u32(0).string("")  # colors, texture_resource
    w.stamp(0).string("").string("").u32(0)  # texture: header, format, data
    w.u32(0).string("").string("")  # uv_coordinates, text, mesh_resource
    return w.string("").u32(0).boolean(False)  # mesh_file: filename, data; mesh_use_embedded_materials


def command_at(periods, t: float, dt: float, n_sub: int, hold: tuple[float, float]) -> tuple[float, float]:
    """The joints' commanded angles at model time t, from the CPG's periods in hand (``periods``: (t_k,
    t_k+1, K) with K its stage commands, ``cpg/stage_commands``): linear between the RK4 steps' starts
    (K's rows 4 j) of the period holding t; past every period in hand, the last one's final command;
    before them all (or with none), ``hold``."""
    for t0, t1, K in periods:
        if t0 <= t < t1:
            x = (t - t0) / dt
            j = min(int(x), n_sub - 1)
            f = x - j
            a, b = K[4 * j], K[4 * j + 4]
            return float(a[0] + f * (b[0] - a[0])), float(a[1] + f * (b[1] - a[1]))
    if periods:
        last = max(periods, key=lambda p: p[0])
        if t >= last[1]:
            return float(last[2][-1, 0]), float(last[2][-1, 1])
    return hold
