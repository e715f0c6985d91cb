"""A pymavlink ground station against `sitl maneuver --wait-for-gcs --signing-key KEY`.

Usage: signed_session.py PORT KEYHEX. Listens on udp 127.0.0.1:PORT (0: a port the system
picks) for the simulator's telemetry and prints `LISTENING <port>` once bound. Without a
signature, and with a wrong key, the vehicle must refuse to arm, set a parameter or start a
mission upload (no COMMAND_ACK, no PARAM_VALUE, no MISSION_REQUEST_INT,
each refusal counted in SYS_STATUS.errors_comm); with the key it obeys; a replayed signed
frame is refused; pymavlink verifies every frame of the vehicle's telemetry.
Every wait is bounded; any failure exits non-zero with a message.
"""
import os
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402 (MAVLink 2 must be chosen before the import)

TIMEOUT = 20.0
# How long a refused request is watched for an answer that must not come.
SILENCE = 3.0
PARAM = b"AIR_VC"


def fail(why):
    print(f"FAIL: {why}", flush=True)
    sys.exit(1)


def wait(conn, kind, condition=lambda m: True, timeout=TIMEOUT):
    end = time.time() + timeout
    while time.time() < end:
        m = conn.recv_match(type=kind, blocking=True, timeout=0.5)
        if m is not None and condition(m):
            return m
    return None


def must(conn, kind, condition=lambda m: True, timeout=TIMEOUT):
    m = wait(conn, kind, condition, timeout)
    if m is None:
        fail(f"no {kind} within {timeout} s")
    return m


def errors_comm(conn):
    return must(conn, "SYS_STATUS").errors_comm


def from_vehicle(m):
    return m.get_srcSystem() == 1


def attempts(conn):
    """Sends the three protected requests once; returns how many frames were sent."""
    conn.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
    conn.mav.param_set_send(1, 1, PARAM, 0.8, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    conn.mav.mission_count_send(1, 1, 1, mavutil.mavlink.MAV_MISSION_TYPE_MISSION)
    return 3


def expect_refused(conn, what, before, sent):
    """No answer to any of the requests, and the refusals counted by the vehicle."""
    end = time.time() + SILENCE
    while time.time() < end:
        m = conn.recv_match(type=["COMMAND_ACK", "PARAM_VALUE", "MISSION_REQUEST_INT", "MISSION_ACK"],
                            blocking=True, timeout=0.5)
        # An answer to this ground station: from the vehicle, addressed to system 255 (the
        # simulator's own scripted upload at start-up is answered to its system, 254).
        if m is not None and m.get_srcSystem() == 1 and getattr(m, "target_system", 255) == 255:
            fail(f"{what}: the vehicle answered {m.get_type()}")
    counted = must(conn, "SYS_STATUS", lambda m: m.errors_comm >= before + sent).errors_comm
    print(f"{what}: refused, errors_comm {before} -> {counted}", flush=True)


def main():
    port, key = int(sys.argv[1]), bytes.fromhex(sys.argv[2])
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    # The socket is bound (to the port the system picked, for PORT 0): say where, so that the
    # simulator is started with this ground station address.
    print(f"LISTENING {conn.port.getsockname()[1]}", flush=True)
    hb = must(conn, "HEARTBEAT", from_vehicle)
    conn.target_system, conn.target_component = 1, 1
    if not hb.get_msgbuf()[2] & 0x01:
        fail("the vehicle's heartbeat is not signed")
    start = must(conn, "LOCAL_POSITION_NED")

    # 1. No signature.
    before = errors_comm(conn)
    expect_refused(conn, "unsigned", before, attempts(conn))

    # 2. A wrong key (the vehicle's frames fail our check too: let them through to watch).
    wrong = bytes(31) + b"\x01"
    conn.setup_signing(wrong, sign_outgoing=True, allow_unsigned_callback=lambda mav, msg_id: True)
    before = errors_comm(conn)
    expect_refused(conn, "wrong key", before, attempts(conn))
    if conn.mav.signing.goodsig_count != 0:
        fail("the vehicle's telemetry verified under the wrong key")

    # 3. The key: every frame of the vehicle must now verify (no unsigned callback).
    bad_before = conn.mav.signing.badsig_count
    conn.setup_signing(key, sign_outgoing=True)
    must(conn, "HEARTBEAT", from_vehicle)
    conn.mav.param_request_read_send(1, 1, PARAM, -1)
    value = must(conn, "PARAM_VALUE", lambda m: m.param_id == "AIR_VC")
    if abs(value.param_value - 0.8) < 1e-6:
        fail("an unauthenticated PARAM_SET changed the parameter")
    conn.mav.param_set_send(1, 1, PARAM, 0.8, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    must(conn, "PARAM_VALUE", lambda m: m.param_id == "AIR_VC" and abs(m.param_value - 0.8) < 1e-6)
    print(f"signed: AIR_VC {value.param_value:.3f} -> 0.800", flush=True)

    goal = (start.x + 0.5, start.y, start.z)
    conn.mav.mission_count_send(1, 1, 1, mavutil.mavlink.MAV_MISSION_TYPE_MISSION)
    must(conn, "MISSION_REQUEST_INT", lambda m: m.seq == 0 and m.target_system == 255)
    conn.mav.mission_item_int_send(
        1, 1, 0, mavutil.mavlink.MAV_FRAME_LOCAL_NED, mavutil.mavlink.MAV_CMD_NAV_WAYPOINT,
        0, 1, 0, 0, 0, 0, int(round(goal[0] * 1e4)), int(round(goal[1] * 1e4)), goal[2],
        mavutil.mavlink.MAV_MISSION_TYPE_MISSION)
    ack = must(conn, "MISSION_ACK", lambda m: m.target_system == 255)
    if ack.type != mavutil.mavlink.MAV_MISSION_ACCEPTED:
        fail(f"mission ack {ack.type}")
    print("signed: mission uploaded", flush=True)

    # 4. Replay: a signed frame accepted once, then the same bytes again.
    unknown = 31999
    frame = conn.mav.command_long_encode(1, 1, unknown, 0, 0, 0, 0, 0, 0, 0, 0).pack(conn.mav)
    conn.write(frame)
    must(conn, "COMMAND_ACK", lambda m: m.command == unknown and m.target_system == 255)
    before = errors_comm(conn)
    conn.write(frame)
    if wait(conn, "COMMAND_ACK", lambda m: m.command == unknown, timeout=SILENCE) is not None:
        fail("a replayed frame was answered")
    counted = must(conn, "SYS_STATUS", lambda m: m.errors_comm >= before + 1).errors_comm
    print(f"replay: refused, errors_comm {before} -> {counted}", flush=True)

    # 5. Arm and fly with the key.
    end = time.time() + TIMEOUT
    while True:
        conn.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        result = must(conn, "COMMAND_ACK", lambda m: m.command == mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM
                      and m.target_system == 255).result
        if result == mavutil.mavlink.MAV_RESULT_ACCEPTED:
            break
        if time.time() > end:
            fail(f"arming refused: {result}")
        # Arming is refused until the vehicle is ready: ask again at its next heartbeat.
        must(conn, "HEARTBEAT", from_vehicle)
    must(conn, "HEARTBEAT", lambda m: m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    conn.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0)
    result = must(conn, "COMMAND_ACK", lambda m: m.command == mavutil.mavlink.MAV_CMD_MISSION_START).result
    if result != mavutil.mavlink.MAV_RESULT_ACCEPTED:
        fail(f"mission start refused: {result}")
    moved = must(conn, "LOCAL_POSITION_NED", lambda m: m.x - start.x > 0.25)
    good, bad = conn.mav.signing.goodsig_count, conn.mav.signing.badsig_count - bad_before
    print(f"armed and moved to x = {moved.x:.3f}; telemetry verified: {good} good, {bad} bad "
          "signatures since the key", flush=True)
    if good < 50 or bad != 0:
        fail("the vehicle's telemetry did not verify")
    print("OK", flush=True)


if __name__ == "__main__":
    main()
