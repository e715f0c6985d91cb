"""A pymavlink ground station session against `sitl maneuver --wait-for-gcs`.

Usage: gcs_session.py PORT [MEDIUM]. Listens on udp 127.0.0.1:PORT for the simulator's
telemetry; MEDIUM (air or water, default air) is where `sitl maneuver --medium` flies.
Parameters, a mission upload, arming and the mission start; a disarm in flight refused
unless forced; no packet lost on the ground link (pymavlink's sequence check).
Every wait is bounded; any failure exits non-zero with a message.
"""
import math
import sys
import time

from pymavlink import mavutil

TIMEOUT = 20.0


def fail(why):
    print(f"FAIL: {why}", flush=True)
    sys.exit(1)


def wait(conn, kind, condition=lambda m: True, timeout=TIMEOUT):
    end = time.time() + timeout
    while time.time() < end:
        m = conn.recv_match(type=kind, blocking=True, timeout=0.5)
        if m is not None and condition(m):
            return m
    fail(f"no {kind} within {timeout} s")


def main():
    port = int(sys.argv[1])
    medium = sys.argv[2] if len(sys.argv) > 2 else "air"
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    hb = wait(conn, "HEARTBEAT", lambda m: m.get_srcSystem() == 1)
    conn.target_system, conn.target_component = 1, 1
    q = wait(conn, "ATTITUDE_QUATERNION")
    norm = math.sqrt(q.q1 ** 2 + q.q2 ** 2 + q.q3 ** 2 + q.q4 ** 2)
    if abs(norm - 1.0) > 1e-3:
        fail(f"attitude quaternion norm {norm}")
    start = wait(conn, "LOCAL_POSITION_NED")
    print(f"heartbeat type {hb.type}, start {start.x:.3f} {start.y:.3f} {start.z:.3f}", flush=True)

    # Parameters: the whole list with one consistent count.
    conn.mav.param_request_list_send(1, 1)
    values, count = {}, None
    end = time.time() + TIMEOUT
    while time.time() < end and (count is None or len(values) < count):
        m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if m is None:
            continue
        if count is not None and m.param_count != count:
            fail(f"param_count {m.param_count} != {count}")
        count = m.param_count
        values[m.param_index] = (m.param_id, m.param_value)
    if count is None or len(values) != count:
        fail(f"got {len(values)} of {count} parameters")
    print(f"{count} parameters", flush=True)
    conn.mav.param_set_send(1, 1, b"AIR_VC", 0.8, mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    wait(conn, "PARAM_VALUE", lambda m: m.param_id == "AIR_VC" and abs(m.param_value - 0.8) < 1e-6)
    conn.mav.param_request_read_send(1, 1, b"AIR_VC", -1)
    wait(conn, "PARAM_VALUE", lambda m: m.param_id == "AIR_VC" and abs(m.param_value - 0.8) < 1e-6)

    # One-item mission 0.5 m north of the start.
    goal = (start.x + 0.5, start.y, start.z)
    conn.mav.mission_count_send(1, 1, 1, mavutil.mavlink.MAV_MISSION_TYPE_MISSION)
    wait(conn, "MISSION_REQUEST_INT", lambda m: m.seq == 0 and m.target_system == 255)
    conn.mav.mission_item_int_send(
        1, 1, 0, mavutil.mavlink.MAV_FRAME_LOCAL_NED, mavutil.mavlink.MAV_CMD_NAV_WAYPOINT,
        0, 1, 0, 0, 0, 0, int(round(goal[0] * 1e4)), int(round(goal[1] * 1e4)), goal[2],
        mavutil.mavlink.MAV_MISSION_TYPE_MISSION)
    ack = wait(conn, "MISSION_ACK", lambda m: m.target_system == 255)
    if ack.type != mavutil.mavlink.MAV_MISSION_ACCEPTED:
        fail(f"mission ack {ack.type}")

    def command(cmd, p1=0.0, p2=0.0):
        conn.mav.command_long_send(1, 1, cmd, 0, p1, p2, 0, 0, 0, 0, 0)
        return wait(conn, "COMMAND_ACK", lambda m: m.command == cmd and m.target_system == 255)

    unknown = 31999
    if command(unknown).result != mavutil.mavlink.MAV_RESULT_UNSUPPORTED:
        fail("unknown command not acked unsupported")
    end = time.time() + TIMEOUT
    while True:
        result = command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0).result
        if result == mavutil.mavlink.MAV_RESULT_ACCEPTED:
            break
        if time.time() > end:
            fail(f"arming refused: {result}")
        time.sleep(0.2)
    wait(conn, "HEARTBEAT", lambda m: m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    if command(mavutil.mavlink.MAV_CMD_MISSION_START).result != mavutil.mavlink.MAV_RESULT_ACCEPTED:
        fail("mission start refused")
    moved = wait(conn, "LOCAL_POSITION_NED", lambda m: m.x - start.x > 0.25)
    print(f"moved to x = {moved.x:.3f}", flush=True)

    # In flight a disarm is refused unless forced (param2 21196), as PX4 and ArduPilot do.
    arm_disarm = mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    if command(arm_disarm, 0.0).result != mavutil.mavlink.MAV_RESULT_DENIED:
        fail("disarm in flight not denied")
    refusal = wait(conn, "STATUSTEXT", lambda m: m.text.startswith("disarm refused"))
    if refusal.text != f"disarm refused: in {medium} (force: param2 21196)":
        fail(f"refusal text {refusal.text!r}")
    wait(conn, "HEARTBEAT", lambda m: m.get_srcSystem() == 1
         and m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    print(f"unforced disarm: denied ({refusal.text})", flush=True)
    if command(arm_disarm, 0.0, 21196.0).result != mavutil.mavlink.MAV_RESULT_ACCEPTED:
        fail("forced disarm refused")
    wait(conn, "HEARTBEAT", lambda m: m.get_srcSystem() == 1
         and not m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    print("forced disarm: accepted", flush=True)

    # One sequence per link: the ground link numbers only what it sends here, so pymavlink's
    # count of lost packets (gaps in the sequence) stays 0.
    if conn.mav_count < 200:
        fail(f"only {conn.mav_count} messages received")
    print(f"link: {conn.mav_count} received, {conn.mav_loss} lost", flush=True)
    if conn.mav_loss != 0:
        fail(f"{conn.mav_loss} packets lost of {conn.mav_count}")
    print("OK", flush=True)


if __name__ == "__main__":
    main()
