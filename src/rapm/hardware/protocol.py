"""The rapm robot wire protocol (UDP, one datagram per message), version 1.

Specified for implementers in ``docs/hardware.md``; this module is the reference
encoder/decoder. Every message is a 16-byte header followed by a payload, all fields
**little-endian**, floats IEEE 754 binary64, no padding beyond what is listed:

====== ==== =========================================================
offset type field
====== ==== =========================================================
0      u32  magic = 0x4D504152 (the bytes ``R A P M``)
4      u8   version = 1
5      u8   type (:data:`HELLO` ... :data:`PING`)
6      u8   n, the number of joints (0 in HELLO)
7      u8   flags (STATE: bit 0 = a truth block follows, bit 1 = it is a platform
                 pose's, 3 + 3 floats instead of 2 + 2; others 0)
8      u32  session (0 until granted by WELCOME)
12     u32  seq (STATE: robot tick; COMMAND: runner sample; else 0)
====== ==== =========================================================

Sequence numbers are compared with serial arithmetic (``int32(a - b) > 0`` means
``a`` is newer), so they may wrap.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
from dataclasses import dataclass

import numpy as np

MAGIC = 0x4D504152
VERSION = 1
HEADER = struct.Struct("<IBBBBII")  # 16 bytes

# message types
HELLO, WELCOME, STATE, ENABLE, DISABLE, COMMAND, BYE, PING, CONTROL = 1, 2, 3, 4, 5, 6, 7, 8, 9
TYPE_NAMES = {
    CONTROL: "CONTROL",
    HELLO: "HELLO",
    WELCOME: "WELCOME",
    STATE: "STATE",
    ENABLE: "ENABLE",
    DISABLE: "DISABLE",
    COMMAND: "COMMAND",
    BYE: "BYE",
    PING: "PING",
}

# WELCOME status
OK, BUSY, BAD_VERSION, BAD_PERIOD = 0, 1, 2, 3
STATUS_NAMES = {
    OK: "ok",
    BUSY: "the robot is owned by another runner",
    BAD_VERSION: "protocol version not supported",
    BAD_PERIOD: "the robot does not run at the requested period",
}

# STATE mode
DISABLED, ENABLED, FAULT = 0, 1, 2
MODE_NAMES = {DISABLED: "disabled", ENABLED: "enabled", FAULT: "fault"}

# STATE fault codes
NO_FAULT, COMMAND_TIMEOUT, BAD_COMMAND, PLANT_FAILURE, LEASE_EXPIRED = 0, 1, 2, 3, 4
FAULT_NAMES = {
    NO_FAULT: "none",
    COMMAND_TIMEOUT: "no command within the command timeout (drive watchdog)",
    BAD_COMMAND: "a command with non-finite torques",
    PLANT_FAILURE: "the machine left its workspace",
    LEASE_EXPIRED: "the owner went silent",
}

FLAG_TRUTH = 0x01
#: STATE flag (with :data:`FLAG_TRUTH`): the truth block is a platform's, ``qe[3]`` [m, m,
#: rad] and ``dqe[3]`` [m/s, m/s, rad/s] (48 bytes) instead of a point's ``qe[2], dqe[2]``.
FLAG_POSE = 0x02
#: Header flag of an authenticated datagram: a 16-byte tag follows the message,
#: ``HMAC-SHA256(key, datagram without the tag)[:16]`` (the flag set before signing).
FLAG_AUTH = 0x80
TAG_SIZE = 16
#: Largest datagram either side reads (a longer one is refused by its size).
MAX_DATAGRAM = 2048

HELLO_BODY = struct.Struct("<I")  # requested period [ns], 0 = any
WELCOME_BODY = struct.Struct("<BxxxII32s")  # status, period_ns, command_timeout_ns, name
# t_ns, mode, fault, drive state, overruns (mod 256), applied_cmd_seq, cmd_latency_ns
STATE_BODY = struct.Struct("<QBBBBIi")
CONTROL_BODY = struct.Struct("<Bxxx")  # a CiA 402 command

# CiA 402-style drive states (STATE byte 26; 0: the robot does not report one)
(NOT_REPORTED, SWITCH_ON_DISABLED, READY_TO_SWITCH_ON, SWITCHED_ON, OPERATION_ENABLED,
 QUICK_STOP_ACTIVE, FAULT_STATE) = range(7)  # fmt: skip
DRIVE_NAMES = {
    NOT_REPORTED: "not reported",
    SWITCH_ON_DISABLED: "switch on disabled",
    READY_TO_SWITCH_ON: "ready to switch on",
    SWITCHED_ON: "switched on",
    OPERATION_ENABLED: "operation enabled",
    QUICK_STOP_ACTIVE: "quick stop active",
    FAULT_STATE: "fault",
}
# CiA 402-style commands (CONTROL body byte 16)
SHUTDOWN, SWITCH_ON, ENABLE_OPERATION, DISABLE_OPERATION, DISABLE_VOLTAGE, QUICK_STOP, \
    FAULT_RESET = range(1, 8)  # fmt: skip
COMMAND_NAMES = {
    SHUTDOWN: "shutdown",
    SWITCH_ON: "switch on",
    ENABLE_OPERATION: "enable operation",
    DISABLE_OPERATION: "disable operation",
    DISABLE_VOLTAGE: "disable voltage",
    QUICK_STOP: "quick stop",
    FAULT_RESET: "fault reset",
}
#: The drive state machine: (state, command) -> next state; any other pair is ignored.
#: ENABLE and DISABLE are the shortcuts (-> operation enabled, -> switch on disabled).
TRANSITIONS = {
    (SWITCH_ON_DISABLED, SHUTDOWN): READY_TO_SWITCH_ON,
    (READY_TO_SWITCH_ON, SWITCH_ON): SWITCHED_ON,
    (SWITCHED_ON, ENABLE_OPERATION): OPERATION_ENABLED,
    (OPERATION_ENABLED, DISABLE_OPERATION): SWITCHED_ON,
    (SWITCHED_ON, SHUTDOWN): READY_TO_SWITCH_ON,
    (OPERATION_ENABLED, SHUTDOWN): READY_TO_SWITCH_ON,
    (READY_TO_SWITCH_ON, DISABLE_VOLTAGE): SWITCH_ON_DISABLED,
    (SWITCHED_ON, DISABLE_VOLTAGE): SWITCH_ON_DISABLED,
    (OPERATION_ENABLED, DISABLE_VOLTAGE): SWITCH_ON_DISABLED,
    (QUICK_STOP_ACTIVE, DISABLE_VOLTAGE): SWITCH_ON_DISABLED,
    (READY_TO_SWITCH_ON, QUICK_STOP): SWITCH_ON_DISABLED,
    (SWITCHED_ON, QUICK_STOP): SWITCH_ON_DISABLED,
    (OPERATION_ENABLED, QUICK_STOP): QUICK_STOP_ACTIVE,
    (FAULT_STATE, FAULT_RESET): SWITCH_ON_DISABLED,
}


def mode_of(drive: int) -> int:
    """The STATE mode byte of a drive state."""
    if drive == OPERATION_ENABLED:
        return ENABLED
    return FAULT if drive == FAULT_STATE else DISABLED


def control(session: int, command: int, seq: int = 0) -> bytes:
    """CONTROL: a CiA 402-style ``command`` to the drive state machine."""
    return _header(CONTROL, 0, session, seq) + CONTROL_BODY.pack(command)


def parse_control(data: bytes) -> int:
    if len(data) < HEADER.size + CONTROL_BODY.size:
        raise ProtocolError("CONTROL too short")
    return CONTROL_BODY.unpack_from(data, HEADER.size)[0]


COMMAND_BODY = struct.Struct("<II")  # state_seq, reserved


class ProtocolError(ValueError):
    """A datagram that is not a valid message of this protocol version."""


@dataclass(frozen=True)
class Header:
    type: int
    n: int
    flags: int
    session: int
    seq: int


def newer(a: int, b: int) -> bool:
    """Whether sequence number ``a`` is newer than ``b`` (serial arithmetic, 32 bit)."""
    d = (a - b) & 0xFFFFFFFF
    return 0 < d < 0x80000000


def _header(kind: int, n: int, session: int, seq: int, flags: int = 0) -> bytes:
    return HEADER.pack(MAGIC, VERSION, kind, n, flags, session & 0xFFFFFFFF, seq & 0xFFFFFFFF)


def parse_header(data: bytes) -> Header:
    if len(data) < HEADER.size:
        raise ProtocolError(f"datagram of {len(data)} bytes is shorter than the header")
    magic, version, kind, n, flags, session, seq = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError(f"bad magic 0x{magic:08x}")
    if version != VERSION:
        raise ProtocolError(f"protocol version {version}, expected {VERSION}")
    if kind not in TYPE_NAMES:
        raise ProtocolError(f"unknown message type {kind}")
    return Header(kind, n, flags, session, seq)


def _floats(data: bytes, offset: int, count: int) -> np.ndarray:
    if len(data) < offset + 8 * count:
        raise ProtocolError(f"datagram of {len(data)} bytes too short for {count} floats")
    return np.frombuffer(data, dtype="<f8", count=count, offset=offset).astype(float)


# ------------------------------------------------------------------ messages
def hello(period_ns: int, nonce: int = 0) -> bytes:
    """HELLO requesting ``period_ns`` (0: any); ``nonce`` in the seq field, echoed by the
    WELCOME."""
    return _header(HELLO, 0, 0, nonce) + HELLO_BODY.pack(period_ns)


def parse_hello(data: bytes) -> int:
    if len(data) < HEADER.size + HELLO_BODY.size:
        raise ProtocolError("HELLO too short")
    return HELLO_BODY.unpack_from(data, HEADER.size)[0]


@dataclass(frozen=True)
class Welcome:
    status: int
    session: int
    n: int
    period_ns: int
    command_timeout_ns: int
    name: str
    torque_limit: tuple  # (n,) [N m]; inf = none


def welcome(w: Welcome, nonce: int = 0) -> bytes:
    """WELCOME ``w``, echoing the HELLO's ``nonce`` in the seq field."""
    lim = np.asarray(w.torque_limit, dtype="<f8").reshape(w.n)
    body = WELCOME_BODY.pack(
        w.status, w.period_ns, w.command_timeout_ns, w.name.encode()[:32].ljust(32, b"\0")
    )
    return _header(WELCOME, w.n, w.session, nonce) + body + lim.tobytes()


def parse_welcome(data: bytes) -> Welcome:
    h = parse_header(data)
    if h.type != WELCOME or len(data) < HEADER.size + WELCOME_BODY.size:
        raise ProtocolError("not a WELCOME")
    status, period, timeout, name = WELCOME_BODY.unpack_from(data, HEADER.size)
    lim = _floats(data, HEADER.size + WELCOME_BODY.size, h.n)
    return Welcome(
        status, h.session, h.n, period, timeout, name.rstrip(b"\0").decode(errors="replace"),
        tuple(lim.tolist()),
    )  # fmt: skip


@dataclass
class State:
    """One STATE message: the robot's tick ``seq``, its clock ``t_ns``, ``mode``,
    ``fault``, the seq of the command it applies, that command's latency [ns] (arrival
    minus the tick of the state it answered; -1 unknown), ``qa`` (n,) [rad] and, from a
    simulated robot, the true ``qe, dqe``: (2,) each of a point machine, (3,) each of a
    platform (the pose [m, m, rad] and its rates)."""

    seq: int
    t_ns: int
    mode: int
    fault: int
    applied_seq: int
    cmd_latency_ns: int
    qa: np.ndarray
    qe: np.ndarray | None = None
    dqe: np.ndarray | None = None
    drive: int = NOT_REPORTED
    overruns: int = 0  # the robot's own overruns so far, mod 256


def state(session: int, s: State) -> bytes:
    flags = FLAG_TRUTH if s.qe is not None else 0
    if flags and len(s.qe) == 3:
        flags |= FLAG_POSE
    n = len(s.qa)
    out = (
        _header(STATE, n, session, s.seq, flags)
        + STATE_BODY.pack(
            s.t_ns,
            s.mode,
            s.fault,
            s.drive,
            s.overruns & 0xFF,
            s.applied_seq & 0xFFFFFFFF,
            s.cmd_latency_ns,
        )
        + np.asarray(s.qa, dtype="<f8").tobytes()
    )
    if flags & FLAG_TRUTH:
        out += np.concatenate([s.qe, s.dqe]).astype("<f8").tobytes()
    return out


def parse_state(data: bytes, h: Header) -> State:
    off = HEADER.size + STATE_BODY.size
    if len(data) < off + 8 * h.n:
        raise ProtocolError("STATE too short")
    t_ns, mode, fault, drive, over, applied, lat = STATE_BODY.unpack_from(data, HEADER.size)
    qa = _floats(data, off, h.n)
    qe = dqe = None
    if h.flags & FLAG_TRUTH:
        m = 3 if h.flags & FLAG_POSE else 2
        x = _floats(data, off + 8 * h.n, 2 * m)
        qe, dqe = x[:m], x[m:]
    return State(h.seq, t_ns, mode, fault, applied, lat, qa, qe, dqe, drive, over)


def command(session: int, seq: int, state_seq: int, tau) -> bytes:
    tau = np.asarray(tau, dtype="<f8")
    return (
        _header(COMMAND, tau.shape[0], session, seq)
        + COMMAND_BODY.pack(state_seq & 0xFFFFFFFF, 0)
        + tau.tobytes()
    )


def parse_command(data: bytes, h: Header) -> tuple[int, np.ndarray]:
    off = HEADER.size + COMMAND_BODY.size
    if len(data) < off + 8 * h.n:
        raise ProtocolError("COMMAND too short")
    (state_seq, _) = COMMAND_BODY.unpack_from(data, HEADER.size)
    return state_seq, _floats(data, off, h.n)


def simple(kind: int, session: int, seq: int = 0) -> bytes:
    """ENABLE, DISABLE, BYE or PING: a bare header."""
    return _header(kind, 0, session, seq)


def period_ns(period: float) -> int:
    return round(period * 1e9)


def _truth_size(flags: int) -> int:
    if not flags & FLAG_TRUTH:
        return 0
    return 48 if flags & FLAG_POSE else 32


def expected_size(h: Header) -> int:
    """The exact size of a message with header ``h`` (without an authentication tag)."""
    n = h.n
    return {
        HELLO: HEADER.size + HELLO_BODY.size,
        WELCOME: HEADER.size + WELCOME_BODY.size + 8 * n,
        STATE: HEADER.size + STATE_BODY.size + 8 * n + _truth_size(h.flags),
        COMMAND: HEADER.size + COMMAND_BODY.size + 8 * n,
        CONTROL: HEADER.size + CONTROL_BODY.size,
    }.get(h.type, HEADER.size)


def check_size(data: bytes, h: Header) -> None:
    """Refuse a datagram shorter or longer than its header says (``n``, flags)."""
    want = expected_size(h)
    if len(data) != want:
        raise ProtocolError(
            f"{TYPE_NAMES[h.type]} of {len(data)} bytes, expected {want} "
            f"(n = {h.n}, flags 0x{h.flags:02x})"
        )


def _tag(key: bytes, body: bytes) -> bytes:
    return hmac.new(key, body, hashlib.sha256).digest()[:TAG_SIZE]


def sign(data: bytes, key: bytes | None) -> bytes:
    """``data`` with :data:`FLAG_AUTH` set and its tag appended (unchanged without a key)."""
    if key is None:
        return data
    b = bytearray(data)
    b[7] |= FLAG_AUTH
    return bytes(b) + _tag(key, bytes(b))


def verify(data: bytes, key: bytes | None) -> bytes:
    """The message of an authenticated datagram, tag removed and flag cleared; a
    :class:`ProtocolError` if it is not authentic (no key: refuses a signed one)."""
    if len(data) < HEADER.size:
        raise ProtocolError(f"datagram of {len(data)} bytes is shorter than the header")
    signed = bool(data[7] & FLAG_AUTH)
    if key is None:
        if signed:
            raise ProtocolError("an authenticated datagram, and this side has no key")
        return data
    if not signed or len(data) < HEADER.size + TAG_SIZE:
        raise ProtocolError("datagram not authenticated (a key is configured)")
    body, tag = data[:-TAG_SIZE], data[-TAG_SIZE:]
    if not hmac.compare_digest(tag, _tag(key, body)):
        raise ProtocolError("datagram with a wrong authentication tag")
    b = bytearray(body)
    b[7] &= ~FLAG_AUTH & 0xFF
    return bytes(b)


def load_key(path, field: str = "--key") -> bytes:
    """The shared key: the bytes of the file ``path`` as they are (at least 16), e.g.
    ``head -c 32 /dev/urandom > link.key``; never given on a command line."""
    from ..errors import ParameterError
    from ..files import read_bytes

    key = read_bytes(path, field, max_bytes=4096)
    if len(key) < 16:
        raise ParameterError(field, str(path), f"holds {len(key)} bytes; a key needs at least 16")
    return key
