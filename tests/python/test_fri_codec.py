"""The FRI wire codec (C++, mpic._core.fri) against Google's protobuf runtime.

Oracle: the .proto schemas in tests/python/fri/ (written from the protocol facts, one per
version: 1.x, 2.5, 2.7) compiled at run time into protobuf message classes.  Random messages
set every field of both messages (each optional field present or absent at random, arrays of
random lengths within their caps, every integer range, negative int32s, random strings); the
test checks, per version and framing:

* mpic's encoding is byte-identical to protobuf's SerializeToString (2.7: inside the
  [u32 LE length][protobuf][u32 LE zlib CRC-32] frame);
* mpic decodes protobuf's bytes to the same fields (bit-exact doubles), and its own bytes too;
* the malformed cases (short, wrong id, bad protobuf, CRC mismatch, NaN, joint count, caps)
  are error codes.

The wire examples of the protocol facts (section 13) are checked literally.
"""
from __future__ import annotations

import math
import random
import struct
import zlib

import numpy as np
import pytest

from mpic import _core
from fri.proto_schema import classes

fri = _core.fri
VERSIONS = ("1", "2.5", "2.7")
MON_ID, CMD_ID = 0x245142, 0x34001

# caps of the repeated fields (protocol facts, section 3)
CAPS = {("Transformation", "matrix"): 12, ("QuaternionTransformation", "element"): 7,
        ("CartesianVector", "element"): 6, ("RobotInfo", "driveState"): 7,
        ("FRIMonitoringMessage", "requestedTransformations"): 5,
        ("MessageCommandData", "commandedTransformations"): 5,
        ("MessageMonitorData", "readIORequest"): 10, ("MessageCommandData", "writeIORequest"): 10}


def rand_double(rng: random.Random) -> float:
    k = rng.random()
    if k < 0.1:
        return rng.choice([0.0, -0.0, 1.0, -1.0, 5e-324, 1.7976931348623157e308, math.pi])
    if k < 0.3:
        return struct.unpack("<d", struct.pack("<Q", rng.getrandbits(64)))[0]
    return rng.uniform(-10, 10)


def finite_double(rng):
    while True:
        d = rand_double(rng)
        if math.isfinite(d):
            return d


def rand_uint(rng, bits):
    return rng.choice([0, 1, 127, 128, 16383, 16384, (1 << bits) - 1, rng.getrandbits(bits),
                       rng.getrandbits(rng.randint(1, bits))])


def fill(msg, rng: random.Random, p: float = 0.6, depth: int = 0):
    """Random content for every field of a protobuf message (required ones always)."""
    D = msg.DESCRIPTOR
    for f in D.fields:
        required = f.is_required or D.name == "JointValues"   # a joint array always has its 7 values
        if not required and rng.random() > p:
            continue
        rep = f.is_repeated
        if D.name == "JointValues":
            getattr(msg, f.name).extend(finite_double(rng) for _ in range(7))
            continue
        cap = CAPS.get((D.name, f.name), 3)
        n = rng.randint(0 if f.type != f.TYPE_MESSAGE else 1, cap) if rep else 1
        for _ in range(n):
            if f.type == f.TYPE_MESSAGE:
                sub = getattr(msg, f.name).add() if rep else getattr(msg, f.name)
                sub.SetInParent()
                fill(sub, rng, p, depth + 1)
                continue
            if f.type == f.TYPE_DOUBLE:
                v = finite_double(rng)
            elif f.type == f.TYPE_UINT32:
                v = rand_uint(rng, 32)
            elif f.type == f.TYPE_UINT64:
                v = rand_uint(rng, 64)
            elif f.type == f.TYPE_INT32:
                v = rng.choice([0, -1, 7, -(1 << 31), (1 << 31) - 1, rng.randint(-(1 << 31), (1 << 31) - 1)])
            elif f.type == f.TYPE_ENUM:
                v = rng.choice(f.enum_type.values).number
            elif f.type == f.TYPE_STRING:
                v = "".join(rng.choice("abcXYZ019._ ") for _ in range(rng.randint(0, 63)))
            else:
                raise AssertionError(f.type)
            if rep:
                getattr(msg, f.name).append(v)
            else:
                setattr(msg, f.name, v)
    return msg


def as_dict(msg) -> dict:
    """A protobuf message as mpic's dict form (field names, present fields only)."""
    out = {}
    for f, v in msg.ListFields():
        if f.type == f.TYPE_MESSAGE:
            out[f.name] = [as_dict(x) for x in v] if f.is_repeated else as_dict(v)
        elif f.is_repeated:
            out[f.name] = list(v)
        else:
            out[f.name] = v
    return out


def bits(x):
    """Doubles by bit pattern (so -0.0 != 0.0 and exactness is checked)."""
    if isinstance(x, dict):
        return {k: bits(v) for k, v in x.items()}
    if isinstance(x, list):
        return [bits(v) for v in x]
    if isinstance(x, float):
        return ("f", struct.pack("<d", x))
    return x


def frame(payload: bytes) -> bytes:
    return struct.pack("<I", len(payload)) + payload + struct.pack("<I", zlib.crc32(payload))


def wire(version, payload):
    return frame(payload) if version == "2.7" else payload


def random_message(version, kind, rng):
    """A random message that fits the 1500-byte datagram (framed, for 2.7)."""
    C = classes(version)
    while True:
        m = C["FRIMonitoringMessage" if kind == "monitoring" else "FRICommandMessage"]()
        fill(m, rng, p=rng.choice([0.2, 0.6, 1.0]))
        m.header.messageIdentifier = MON_ID if kind == "monitoring" else CMD_ID
        if m.ByteSize() <= 1500 - 8:
            return m


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("kind", ["monitoring", "command"])
def test_random_messages_match_protobuf(version, kind):
    rng = random.Random(zlib.crc32(f"{version}/{kind}".encode()))
    enc = getattr(fri, f"encode_{kind}")
    dec = getattr(fri, f"decode_{kind}")
    for i in range(300):
        m = random_message(version, kind, rng)
        ref = m.SerializeToString()
        d = as_dict(m)
        ours = enc(d, version)
        assert ours == wire(version, ref), f"message {i}: bytes differ from protobuf's\n{m}"
        err, back = dec(wire(version, ref), version)
        assert err == "ok", f"message {i}: {err}\n{m}"
        assert bits(back) == bits(d), f"message {i}: decoded fields differ"
        # and protobuf parses mpic's bytes to the same message
        payload = ours[4:-4] if version == "2.7" else ours
        m2 = type(m)()
        m2.ParseFromString(payload)
        assert m2 == m


def test_every_field_is_exercised():
    """The random generator reaches every field of every message of each schema."""
    for version in VERSIONS:
        C = classes(version)
        seen = set()
        rng = random.Random(1)

        def walk(msg):
            for f, v in msg.ListFields():
                seen.add((msg.DESCRIPTOR.name, f.name))
                if f.type == f.TYPE_MESSAGE:
                    for x in (v if f.is_repeated else [v]):
                        walk(x)
        for kind in ("monitoring", "command"):
            for _ in range(200):
                walk(random_message(version, kind, rng))
        every = {(d.name, f.name) for d in map(lambda c: c.DESCRIPTOR, C.values()) for f in d.fields}
        assert every - seen == set(), f"{version}: fields never set {sorted(every - seen)}"


def test_packed_and_unpacked_joint_values_decode_alike():
    rng = random.Random(3)
    for version in VERSIONS:
        m = random_message(version, "monitoring", rng)
        m.monitorData.measuredJointPosition.value[:] = [finite_double(rng) for _ in range(7)]
        m.robotInfo.driveState[:] = [2] * 7
        ref = m.SerializeToString()
        # re-encode JointValues of measuredJointPosition packed by hand
        vals = list(m.monitorData.measuredJointPosition.value)
        jv_unpacked = b"".join(b"\x09" + struct.pack("<d", v) for v in vals)
        jv_packed = b"\x0a\x38" + b"".join(struct.pack("<d", v) for v in vals)
        assert jv_unpacked in ref
        # monitorData with measuredJointPosition packed (the enclosing length shrinks by 5)
        md = m.monitorData.SerializeToString().replace(bytes([0x0a, 63]) + jv_unpacked,
                                                       bytes([0x0a, 58]) + jv_packed, 1)
        head = m.header.SerializeToString()
        alt = b"\x0a" + bytes([len(head)]) + head + b"\x1a" + _varint(len(md)) + md
        err, d = fri.decode_monitoring(wire(version, alt), version)
        assert err == "ok"
        assert bits(d["monitorData"]["measuredJointPosition"]["value"]) == bits(vals)
        # unpacked driveState decodes to the same values as the packed one
        ri = b"\x12" + _varint(14) + b"".join(b"\x28\x02" for _ in range(7))
        err, d = fri.decode_monitoring(wire(version, b"\x0a" + bytes([len(head)]) + head + ri), version)
        assert err == "ok" and d["robotInfo"]["driveState"] == [2] * 7


def _varint(n):
    out = bytearray()
    while n >= 0x80:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def test_facts_wire_examples():
    """Section 13 of the protocol facts: the 1.15 torque command and the 2.7 header-only answer."""
    q, t = [0.1 * i for i in range(7)], [0.5 * i for i in range(7)]
    b = fri.encode_command({"header": {"messageIdentifier": CMD_ID, "sequenceCounter": 150,
                                       "reflectedSequenceCounter": 150},
                            "commandData": {"jointPosition": {"value": q}, "jointTorque": {"value": t}}}, "1")
    assert len(b) == 145
    assert b[:15] == bytes.fromhex("0a0a 0881800d 109601 189601 128201".replace(" ", ""))
    assert b[15:17] == bytes.fromhex("0a3f") and b[17] == 0x09
    assert b[17:80] == b"".join(b"\x09" + struct.pack("<d", v) for v in q)
    assert b[80:82] == bytes.fromhex("1a3f")
    h = fri.encode_command({"header": {"messageIdentifier": CMD_ID, "sequenceCounter": 50,
                                       "reflectedSequenceCounter": 50}}, "2.7")
    payload = bytes.fromhex("0a0808 81800d 1032 1832".replace(" ", ""))
    assert h == bytes.fromhex("0a000000") + payload + struct.pack("<I", zlib.crc32(payload))
    assert fri.crc32(b"123456789") == 0xCBF43926
    # a packed wrench command: 12 32 0a 30 <48 bytes>
    w = fri.encode_command({"header": {"messageIdentifier": CMD_ID, "sequenceCounter": 1,
                                       "reflectedSequenceCounter": 1},
                            "commandData": {"cartesianWrenchFeedForward": {"element": [1.0] * 6}}}, "2.5")
    assert bytes.fromhex("12320a30") in w


def _valid(version, rng):
    return random_message(version, "monitoring", rng)


@pytest.mark.parametrize("version", VERSIONS)
def test_malformed_datagrams_are_error_codes(version):
    rng = random.Random(7)
    m = _valid(version, rng)
    m.monitorData.measuredJointPosition.value[:] = [0.0] * 7
    good = wire(version, m.SerializeToString())
    assert fri.decode_monitoring(good, version)[0] == "ok"
    assert fri.decode_monitoring(b"", version)[0] == "empty datagram"
    assert fri.decode_monitoring(b"\x00" * 1501, version)[0] == "datagram longer than 1500 bytes"
    bad = bytearray(good)
    if version == "2.7":
        assert fri.decode_monitoring(good[:-1], version)[0] == "2.7 frame length does not fit the datagram"
        assert fri.decode_monitoring(good[:5], version)[0] == "2.7 frame length does not fit the datagram"
        bad[-1] ^= 0x01
        assert fri.decode_monitoring(bytes(bad), version)[0] == "2.7 frame CRC-32 mismatch"
        bad = bytearray(good)
        bad[10] ^= 0x40
        assert fri.decode_monitoring(bytes(bad), version)[0] == "2.7 frame CRC-32 mismatch"
    else:
        assert fri.decode_monitoring(good[:-1], version)[0] != "ok"
    # wrong message identifier
    m2 = type(m)()
    m2.CopyFrom(m)
    m2.header.messageIdentifier = CMD_ID
    assert fri.decode_monitoring(wire(version, m2.SerializeToString()), version)[0] == "wrong message identifier"
    # missing required field (connectionInfo.quality), by raw bytes
    head = m.header.SerializeToString()
    raw = b"\x0a" + bytes([len(head)]) + head + b"\x22\x02\x08\x04"
    assert fri.decode_monitoring(wire(version, raw), version)[0] == "missing required field"
    assert fri.decode_monitoring(wire(version, b"\x22\x04\x08\x04\x10\x02"), version)[0] == "missing required field"
    # bad protobuf: wire-type mismatch, truncated length, group wire type
    assert fri.decode_monitoring(wire(version, b"\x08\x01"), version)[0] == "invalid protobuf"
    assert fri.decode_monitoring(wire(version, b"\x0a\x7f\x08"), version)[0] == "invalid protobuf"
    hdr = b"\x0a" + bytes([len(head)]) + head
    assert fri.decode_monitoring(wire(version, hdr), version)[0] == "ok"
    assert fri.decode_monitoring(wire(version, hdr + b"\x0b"), version)[0] == "invalid protobuf"
    assert fri.decode_monitoring(wire(version, hdr + b"\x22\x02\x08"), version)[0] == "invalid protobuf"
    # NaN in a joint array
    m3 = type(m)()
    m3.CopyFrom(m)
    m3.monitorData.measuredJointPosition.value[3] = float("nan")
    assert fri.decode_monitoring(wire(version, m3.SerializeToString()), version)[0] == "non-finite value"
    # 6 joint values (the SDK's index drift case) and 8
    for n in (6, 8):
        m4 = type(m)()
        m4.CopyFrom(m)
        m4.monitorData.measuredJointPosition.value[:] = [0.0] * n
        assert fri.decode_monitoring(wire(version, m4.SerializeToString()), version)[0] == \
            "joint array without exactly 7 values"
    # out-of-range session state
    raw = b"\x0a" + bytes([len(head)]) + head + b"\x22\x04\x08\x05\x10\x02"
    assert fri.decode_monitoring(wire(version, raw), version)[0] == "session state or quality out of range"
    # array beyond its cap: 6 requested transformations
    C = classes(version)
    m5 = C["FRIMonitoringMessage"]()
    m5.header.CopyFrom(m.header)
    for _ in range(6):
        m5.requestedTransformations.add(name="t")
    assert fri.decode_monitoring(wire(version, m5.SerializeToString()), version)[0] == \
        "array or string beyond its cap"


def test_version_detection():
    rng = random.Random(11)
    for _ in range(50):
        for version in VERSIONS:
            m = _valid(version, rng)
            got = fri.detect_version(wire(version, m.SerializeToString()))
            assert got is not None
            if version == "2.7":
                assert got == ("2.7", True)
            elif version == "1":
                has3 = m.HasField("monitorData") and m.monitorData.HasField("commandedJointPosition")
                # a matrix of more than 7 values is 1.x too (2.x quaternions hold 7)
                big = any(len(t.matrix) > 7 for t in m.requestedTransformations)
                if has3 or big:
                    assert got == ("1", True)
                else:   # nothing 1.x-specific: undecided
                    assert got[1] is False
            else:
                assert got[0] == "2.5"


def test_fuzzed_datagrams_through_the_binding():
    """1e5 random and mutated datagrams through the Python entry points (the C++ test
    tests/cpp/test_fri.cpp checks the same with an allocation counter): never an exception, the
    client's arrays always finite, every answer a valid command."""
    import numpy as np
    rng = random.Random(12345)
    seeds = [wire(v, random_message(v, "monitoring", rng).SerializeToString()) for v in VERSIONS for _ in range(20)]
    clients = [fri.FriClient(v) for v in ("auto", "1", "2.5", "2.7")]
    ok = 0
    for i in range(100_000):
        b = bytearray(rng.choice(seeds))
        kind = i % 5
        if kind == 0:
            b = bytearray(rng.getrandbits(8) for _ in range(rng.randrange(0, 64)))
        elif kind == 1:
            for _ in range(rng.randint(1, 3)):
                b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
        elif kind == 2:
            b = b[:rng.randrange(len(b) + 1)]
        elif kind == 3:
            at = rng.randrange(len(b))
            b[at:at + 8] = b"\xff" * 8          # a NaN pattern where a double may be
        data = bytes(b)
        a, c = fri.fuzz_decode(data, VERSIONS[i % 3])
        assert a in fri.ERRORS and c in fri.ERRORS
        if i % 7 == 0:               # every kind of mutation reaches the clients
            for cl in clients:
                if cl.receive(data) == "ok":
                    ok += 1
                    assert np.isfinite(cl.measured_position).all() and np.isfinite(cl.external_torque).all()
                    if cl.answer_due:
                        ans = cl.answer(np.ones(7), None)
                        assert fri.decode_command(ans, cl.version)[0] == "ok"
    assert ok > 100


def _over_cap(msg) -> bool:
    """Whether a parsed protobuf message has an array beyond the caps of its schema."""
    D = msg.DESCRIPTOR
    for f, v in msg.ListFields():
        if f.is_repeated and len(v) > CAPS.get((D.name, f.name), 10 ** 9):
            return True
        if f.type == f.TYPE_MESSAGE and any(_over_cap(x) for x in (v if f.is_repeated else [v])):
            return True
    return False


def _as_schema(payload: bytes, version: str, kind: str):
    """Protobuf's reading of payload under version's schema, unknown fields dropped, or None
    when a required field of that schema is missing."""
    m = classes(version)["FRIMonitoringMessage" if kind == "monitoring" else "FRICommandMessage"]()
    try:
        m.ParseFromString(payload)
    except Exception:          # noqa: BLE001 - protobuf: missing required fields
        return None
    m.DiscardUnknownFields()
    return m if m.IsInitialized() else None


@pytest.mark.parametrize("kind", ["monitoring", "command"])
def test_cross_schema_decoding_and_encode_side_filtering(kind):
    """FRI §2/§3: the schemas tolerate each other (unknown fields skipped).  A message of one
    schema decoded under another gives protobuf's reading under that schema (an array beyond
    that schema's cap is an error, as nanopb's), and encoding a dict of one schema under another
    writes exactly the other schema's fields (e.g. commandedJointPosition only for 1.x,
    externalForce only for 2.7, endOfMessageData never for 2.7)."""
    dec = getattr(fri, f"decode_{kind}")
    enc = getattr(fri, f"encode_{kind}")
    rng = random.Random(zlib.crc32(f"cross/{kind}".encode()))
    checked = 0
    for src in VERSIONS:
        for dst in VERSIONS:
            if src == dst:
                continue
            for i in range(150):
                m = random_message(src, kind, rng)
                if dst == "1" and kind == "monitoring" and m.HasField("ipoData") and m.ipoData.clientCommandMode == 4:
                    # CARTESIAN_POSE (2.x only): nanopb keeps an enum value unknown to its schema as
                    # the integer (so does mpic), Google's proto2 runtime drops it: no oracle
                    continue
                payload = m.SerializeToString()
                ref = _as_schema(payload, dst, kind)
                err, back = dec(wire(dst, payload), dst)
                if ref is None:
                    assert err == "missing required field", (src, dst, i, err)
                    continue
                if _over_cap(ref):
                    assert err == "array or string beyond its cap", (src, dst, i, err)
                    continue
                assert err == "ok", (src, dst, i, err)
                assert bits(back) == bits(as_dict(ref)), (src, dst, i)
                # encode side: the source dict under the destination schema = protobuf's bytes
                ours = enc(as_dict(m), dst)
                assert ours == wire(dst, ref.SerializeToString()), (src, dst, i)
                checked += 1
    assert checked > 500


@pytest.mark.parametrize("version", VERSIONS)
def test_client_answers_equal_a_protobuf_reference_per_state(version):
    """FRI §7-§8: the client's answer to each state, byte for byte against the answer built with
    protobuf from the rules: IDLE nothing; MONITORING_* 2.x the header only, 1.x the header and
    jointPosition = the last commandedJointPosition (zeros before one arrived, kept when absent);
    COMMANDING_WAIT ipo positions and, in TORQUE mode, zero torques; COMMANDING_ACTIVE ipo
    positions and the torques given (positions only outside TORQUE mode).  The command counter
    counts the answers sent; the reflected counter is the triggering datagram's."""
    C = classes(version)
    rng = random.Random(zlib.crc32(f"answers/{version}".encode()))
    for trial in range(40):
        mode = rng.choice([3, 3, 1])               # TORQUE, or JOINT_POSITION
        c = fri.FriClient(version, "ipo")
        sent = 0
        echo = [0.0] * 7
        for step in range(12):
            state = rng.choice([0, 1, 2, 3, 4])
            m = random_message(version, "monitoring", rng)
            m.connectionInfo.sessionState = state
            m.connectionInfo.quality = 3
            m.connectionInfo.receiveMultiplier = 1
            if state >= 3:
                m.ipoData.jointPosition.value[:] = [finite_double(rng) for _ in range(7)]
                m.ipoData.clientCommandMode = mode
            if version == "1" and m.HasField("monitorData") and m.monitorData.HasField("commandedJointPosition"):
                echo = list(m.monitorData.commandedJointPosition.value)
            assert c.receive(wire(version, m.SerializeToString())) == "ok"
            tau = [finite_double(rng) for _ in range(7)]
            got = c.answer(np.asarray(tau), None)
            if state == 0:
                assert got == b""
                continue
            ref = C["FRICommandMessage"]()
            ref.header.messageIdentifier = CMD_ID
            ref.header.sequenceCounter = sent
            ref.header.reflectedSequenceCounter = m.header.sequenceCounter
            if state <= 2 and version == "1":
                ref.commandData.jointPosition.value[:] = echo
            elif state >= 3:
                ref.commandData.jointPosition.value[:] = list(m.ipoData.jointPosition.value)
                if mode == 3:
                    ref.commandData.jointTorque.value[:] = tau if state == 4 else [0.0] * 7
            assert got == wire(version, ref.SerializeToString()), (trial, step, state, mode)
            sent += 1
