"""A pymavlink ground station session against `sitl maneuver --wait-for-gcs`.

Usage: gcs_session.py PORT [MEDIUM]. Listens on udp 127.0.0.1:PORT (0: a port the system
picks) for the simulator's telemetry and prints `LISTENING <port>` once bound; MEDIUM (air or
water, default air) is where `sitl maneuver --medium` flies.
Parameters, a mission upload, arming and the mission start; a disarm in flight refused
unless forced; the modes (DO_SET_MODE, SET_MODE, DO_SET_STANDARD_MODE, AVAILABLE_MODES),
the mission's current item and the stream rates (SET/GET_MESSAGE_INTERVAL); the geodetic
origin and home (MAV_CMD_DO_SET_GLOBAL_ORIGIN in COMMAND_INT, MAV_CMD_DO_SET_HOME); no packet lost
on the ground link (pymavlink's sequence check).
Every wait is bounded; any failure exits non-zero with a message.
"""
import math
import sys
import time

from pymavlink import mavutil

TIMEOUT = 20.0
# Messages the vehicle sends in this session that pymavlink 2.4.50's dialect does not define
# (the one PROTOCOL_VERSION answer).
UNKNOWN_TO_PYMAVLINK = 1
# The modes in PX4's custom-mode layout (main mode AUTO 4 in bits 16-23, the sub mode in
# bits 24-31): Ready (on the stand), Hold (LOITER 3), Mission (4), Return (RTL 5).
READY, HOLD, MISSION, RETURN = 0x01040000, 0x03040000, 0x04040000, 0x05040000
ATTITUDE_ID, SYS_STATUS_ID = 30, 1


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


def discovery(conn, command):
    """PING, TIMESYNC, COMMAND_INT, MAV_CMD_REQUEST_MESSAGE and the MAVFTP NAK."""
    conn.mav.ping_send(int(time.time() * 1e6), 41, 0, 0)
    wait(conn, "PING", lambda m: m.seq == 41 and m.target_system == 255)
    conn.mav.timesync_send(0, 123456789)
    sync = wait(conn, "TIMESYNC", lambda m: m.ts1 == 123456789)
    if sync.tc1 <= 0:
        fail(f"timesync tc1 {sync.tc1}")
    conn.mav.command_int_send(1, 1, 0, 31999, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    ack = wait(conn, "COMMAND_ACK", lambda m: m.command == 31999)
    if ack.result != mavutil.mavlink.MAV_RESULT_UNSUPPORTED:
        fail(f"COMMAND_INT ack {ack.result}")
    request = mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE
    if command(request, mavutil.mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result != 0:
        fail("AUTOPILOT_VERSION request refused")
    version = wait(conn, "AUTOPILOT_VERSION")
    if not version.capabilities & mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2:
        fail(f"capabilities {version.capabilities:#x}")
    # PROTOCOL_VERSION (300) is deprecated: pymavlink 2.4.50's dialects no longer define it.
    if command(request, 300).result != 0:
        fail("PROTOCOL_VERSION request refused")
    wait(conn, "UNKNOWN_300")
    # Any streamed message on request (HOME_POSITION: MAVSDK asks for it until it has home);
    # RC_CHANNELS is not streamed (no radio).
    if command(request, mavutil.mavlink.MAVLINK_MSG_ID_HOME_POSITION).result != 0:
        fail("HOME_POSITION request refused")
    wait(conn, "HOME_POSITION")
    if command(request, mavutil.mavlink.MAVLINK_MSG_ID_RC_CHANNELS).result != \
            mavutil.mavlink.MAV_RESULT_UNSUPPORTED:
        fail("RC_CHANNELS request not unsupported")
    payload = [0] * 251
    payload[3] = 3  # ListDirectory
    conn.mav.file_transfer_protocol_send(0, 1, 1, payload)
    nak = wait(conn, "FILE_TRANSFER_PROTOCOL", lambda m: m.target_system == 255)
    if nak.payload[3] != 129 or nak.payload[5] != 3:
        fail(f"FTP answer {list(nak.payload[:13])}")
    print(f"discovery: ping, timesync, COMMAND_INT, versions (capabilities {version.capabilities:#x}), FTP NAK",
          flush=True)


def geodetic(conn, origin):
    """MAV_CMD_DO_SET_GLOBAL_ORIGIN (COMMAND_INT, exact to 1e-7 degree) and MAV_CMD_DO_SET_HOME
    (param1 = 1: here), both answered with the point in force."""
    lat, lon, alt = origin.latitude + 123, origin.longitude - 456, origin.altitude + 789
    conn.mav.command_int_send(1, 1, mavutil.mavlink.MAV_FRAME_GLOBAL,
                              mavutil.mavlink.MAV_CMD_DO_SET_GLOBAL_ORIGIN, 0, 0,
                              0, 0, 0, 0, lat, lon, alt / 1000.0)
    ack = wait(conn, "COMMAND_ACK", lambda m: m.command == mavutil.mavlink.MAV_CMD_DO_SET_GLOBAL_ORIGIN)
    if ack.result != mavutil.mavlink.MAV_RESULT_ACCEPTED:
        fail(f"DO_SET_GLOBAL_ORIGIN ack {ack.result}")
    moved = wait(conn, "GPS_GLOBAL_ORIGIN", lambda m: m.latitude == lat)
    if (moved.longitude, moved.altitude) != (lon, alt):
        fail(f"origin set to {moved}, not {lat}, {lon}, {alt}")
    conn.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_DO_SET_HOME, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = wait(conn, "COMMAND_ACK", lambda m: m.command == mavutil.mavlink.MAV_CMD_DO_SET_HOME)
    if ack.result != mavutil.mavlink.MAV_RESULT_ACCEPTED:
        fail(f"DO_SET_HOME ack {ack.result}")
    home = wait(conn, "HOME_POSITION", lambda m: abs(m.latitude - lat) < 1000)
    print(f"origin moved to {lat / 1e7:.7f}, {lon / 1e7:.7f}, {alt / 1000:.3f} m; "
          f"home set here: {home.latitude / 1e7:.7f}, {home.longitude / 1e7:.7f}", flush=True)


def mode_is(conn, custom_mode):
    wait(conn, "HEARTBEAT", lambda m: m.get_srcSystem() == 1 and m.custom_mode == custom_mode)


def modes_on_the_stand(conn, command):
    """Disarmed: Ready; the modes listed; Hold and Mission need arming; unknown modes refused."""
    mode_is(conn, READY)
    mavlink = mavutil.mavlink
    if command(mavlink.MAV_CMD_REQUEST_MESSAGE, 435).result != mavlink.MAV_RESULT_ACCEPTED:
        fail("AVAILABLE_MODES request refused")
    listed = [wait(conn, "AVAILABLE_MODES") for _ in range(4)]
    if [(m.mode_index, m.custom_mode) for m in listed] != [(1, READY), (2, HOLD), (3, MISSION), (4, RETURN)]:
        fail(f"available modes {listed}")
    if listed[0].properties & mavlink.MAV_MODE_PROPERTY_NOT_USER_SELECTABLE == 0:
        fail("Ready selectable")
    current = wait(conn, "CURRENT_MODE")
    if current.custom_mode != READY:
        fail(f"current mode {current}")
    set_mode = mavlink.MAV_CMD_DO_SET_MODE
    for sub, expected in [(4, mavlink.MAV_RESULT_DENIED), (3, mavlink.MAV_RESULT_DENIED),
                          (9, mavlink.MAV_RESULT_UNSUPPORTED)]:
        result = command(set_mode, 1, 4, sub).result
        if result != expected:
            fail(f"DO_SET_MODE AUTO/{sub} on the stand: {result}, not {expected}")
    standard = mavlink.MAV_CMD_DO_SET_STANDARD_MODE
    if command(standard, 1).result != mavlink.MAV_RESULT_FAILED:
        fail("standard POSITION_HOLD (a manual mode) not failed")
    print("modes on the stand: Ready, 4 modes listed, Hold and Mission denied, unknown refused",
          flush=True)


def stream_rates(conn, command):
    """ATTITUDE slowed to 5 Hz (200 ms of vehicle time apart), read back, then the default."""
    mavlink = mavutil.mavlink
    set_interval = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    if command(set_interval, ATTITUDE_ID, 200000).result != mavlink.MAV_RESULT_ACCEPTED:
        fail("SET_MESSAGE_INTERVAL refused")
    wait(conn, "MESSAGE_INTERVAL", lambda m: m.message_id == ATTITUDE_ID and m.interval_us == 200000)
    # The first one may come on the next tick after the request; from then on 200 ms apart.
    stamps = [wait(conn, "ATTITUDE").time_boot_ms for _ in range(4)]
    if [b - a for a, b in zip(stamps[1:], stamps[2:])] != [200, 200]:
        fail(f"ATTITUDE at {stamps} ms")
    if command(mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, SYS_STATUS_ID).result != 0:
        fail("GET_MESSAGE_INTERVAL refused")
    wait(conn, "MESSAGE_INTERVAL", lambda m: m.message_id == SYS_STATUS_ID and m.interval_us == 500000)
    if command(set_interval, 0, -1).result != mavlink.MAV_RESULT_DENIED:
        fail("HEARTBEAT turned off")
    if command(set_interval, ATTITUDE_ID, 0).result != mavlink.MAV_RESULT_ACCEPTED:
        fail("default rate refused")
    wait(conn, "MESSAGE_INTERVAL", lambda m: m.message_id == ATTITUDE_ID and m.interval_us == 20000)
    print("stream rates: ATTITUDE at 200 ms, SYS_STATUS at 500 ms, HEARTBEAT stays", flush=True)


def modes_in_flight(conn, command):
    """Hold, the current item, Mission by SET_MODE, Return by standard mode."""
    mavlink = mavutil.mavlink
    ok = mavlink.MAV_RESULT_ACCEPTED
    if command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4, 3).result != ok:
        fail("Hold refused")
    mode_is(conn, HOLD)
    current = mavlink.MAV_CMD_DO_SET_MISSION_CURRENT
    if command(current, 0).result != ok:
        fail("current item 0 refused")
    wait(conn, "MISSION_CURRENT", lambda m: m.seq == 0)
    if command(current, 7).result != mavlink.MAV_RESULT_FAILED:
        fail("current item 7 of 2 not failed")
    conn.mav.set_mode_send(1, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, MISSION)
    ack = wait(conn, "COMMAND_ACK", lambda m: m.command == mavlink.MAV_CMD_DO_SET_MODE)
    if ack.result != ok:
        fail(f"SET_MODE Mission: {ack.result}")
    mode_is(conn, MISSION)
    if command(mavlink.MAV_CMD_DO_SET_STANDARD_MODE, 5).result != ok:
        fail("standard SAFE_RECOVERY refused")
    mode_is(conn, RETURN)
    print("modes in flight: Hold, current item 0, Mission by SET_MODE, Return by standard mode",
          flush=True)


def main():
    port = int(sys.argv[1])
    medium = sys.argv[2] if len(sys.argv) > 2 else "air"
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=190)
    # The socket is bound (to the port the system picked, for PORT 0): say where, so that the
    # simulator is started with this ground station address.
    print(f"LISTENING {conn.port.getsockname()[1]}", flush=True)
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

    # Two-item mission 0.5 m and 1 m north of the start.
    goals = [(start.x + 0.5, start.y, start.z), (start.x + 1.0, start.y, start.z)]
    conn.mav.mission_count_send(1, 1, len(goals), mavutil.mavlink.MAV_MISSION_TYPE_MISSION)
    for seq, goal in enumerate(goals):
        wait(conn, "MISSION_REQUEST_INT", lambda m: m.seq == seq and m.target_system == 255)
        conn.mav.mission_item_int_send(
            1, 1, seq, mavutil.mavlink.MAV_FRAME_LOCAL_NED, mavutil.mavlink.MAV_CMD_NAV_WAYPOINT,
            0, 1, 0, 0, 0, 0, int(round(goal[0] * 1e4)), int(round(goal[1] * 1e4)), goal[2],
            mavutil.mavlink.MAV_MISSION_TYPE_MISSION)
    ack = wait(conn, "MISSION_ACK", lambda m: m.target_system == 255)
    if ack.type != mavutil.mavlink.MAV_MISSION_ACCEPTED:
        fail(f"mission ack {ack.type}")

    def command(cmd, p1=0.0, p2=0.0, p3=0.0):
        conn.mav.command_long_send(1, 1, cmd, 0, p1, p2, p3, 0, 0, 0, 0)
        return wait(conn, "COMMAND_ACK", lambda m: m.command == cmd and m.target_system == 255)

    unknown = 31999
    if command(unknown).result != mavutil.mavlink.MAV_RESULT_UNSUPPORTED:
        fail("unknown command not acked unsupported")
    discovery(conn, command)
    modes_on_the_stand(conn, command)
    stream_rates(conn, command)
    on_stand = wait(conn, "EXTENDED_SYS_STATE")
    if on_stand.landed_state != mavutil.mavlink.MAV_LANDED_STATE_ON_GROUND:
        fail(f"landed state on the stand {on_stand.landed_state}")
    prearm = mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK
    status = wait(conn, "SYS_STATUS", lambda m: m.onboard_control_sensors_health & prearm)
    if not 0 <= status.battery_remaining <= 100:
        fail(f"battery_remaining {status.battery_remaining}")
    attitude = wait(conn, "ATTITUDE")
    if abs(attitude.roll) > 0.2 or abs(attitude.pitch) > 0.2:
        fail(f"attitude on the stand {attitude}")
    pressure = wait(conn, "SCALED_PRESSURE")
    if pressure.press_abs < 1013.2 or (medium == "water") != (pressure.press_diff > 1.0):
        fail(f"pressure {pressure.press_abs} hPa ({pressure.press_diff} hPa of water) in {medium}")
    origin = wait(conn, "GPS_GLOBAL_ORIGIN")
    home = wait(conn, "HOME_POSITION")
    if (home.latitude, home.longitude, home.altitude) != (origin.latitude, origin.longitude, origin.altitude):
        fail(f"home before arming {home} is not the origin {origin}")
    where = wait(conn, "GLOBAL_POSITION_INT")
    # On the stand the vehicle is within metres of the origin (1e-7 degree is 11 mm).
    if abs(where.lat - origin.latitude) > 1000 or abs(where.lon - origin.longitude) > 2000:
        fail(f"global position {where} far from the origin {origin}")
    print(f"on the stand: pre-arm check passed, battery {status.battery_remaining} %, "
          f"{pressure.press_abs:.1f} hPa, at {where.lat / 1e7:.7f}, {where.lon / 1e7:.7f}", flush=True)
    geodetic(conn, origin)
    end = time.time() + TIMEOUT
    while True:
        result = command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0).result
        if result == mavutil.mavlink.MAV_RESULT_ACCEPTED:
            break
        if time.time() > end:
            fail(f"arming refused: {result}")
        # Arming is refused until the vehicle is ready: ask again at its next heartbeat.
        wait(conn, "HEARTBEAT", lambda m: m.get_srcSystem() == 1)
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
    in_air = wait(conn, "EXTENDED_SYS_STATE")
    if in_air.landed_state != mavutil.mavlink.MAV_LANDED_STATE_IN_AIR:
        fail(f"landed state in flight {in_air.landed_state}")

    # Mission progress: item 0 reached, item 1 current.
    wait(conn, "MISSION_ITEM_REACHED", lambda m: m.seq == 0)
    current = wait(conn, "MISSION_CURRENT", lambda m: m.seq == 1)
    if current.total != 2 or current.mission_state != mavutil.mavlink.MISSION_STATE_ACTIVE:
        fail(f"mission current {current}")
    print("mission: item 0 reached, item 1 of 2 current", flush=True)
    modes_in_flight(conn, command)
    if command(arm_disarm, 0.0, 21196.0).result != mavutil.mavlink.MAV_RESULT_ACCEPTED:
        fail("forced disarm refused")
    wait(conn, "HEARTBEAT", lambda m: m.get_srcSystem() == 1
         and not m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    print("forced disarm: accepted", flush=True)

    # One sequence per link: the ground link numbers only what it sends here, so pymavlink's
    # count of lost packets (gaps in the sequence) stays 0, but for the one PROTOCOL_VERSION
    # answer: pymavlink leaves messages its dialect does not define out of the sequence check,
    # so that frame counts as one lost.
    if conn.mav_count < 200:
        fail(f"only {conn.mav_count} messages received")
    lost = conn.mav_loss - UNKNOWN_TO_PYMAVLINK
    print(f"link: {conn.mav_count} received, {lost} lost (raw {conn.mav_loss})", flush=True)
    if lost != 0:
        fail(f"{lost} packets lost of {conn.mav_count}")
    print("OK", flush=True)


if __name__ == "__main__":
    main()
