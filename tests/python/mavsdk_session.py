"""A MAVSDK ground station session against `sitl maneuver --wait-for-gcs --gcs listen:IP:PORT`.

Usage: mavsdk_session.py PORT. Connects out to the simulator's ground-station port
(`udpout://127.0.0.1:PORT`, which `sitl` bound and keeps; it answers the first ground station
that sends, here MAVSDK's heartbeat). MAVSDK 4 (the PyPI `mavsdk` package) runs the MAVSDK
C++ library in this process: no mavsdk_server, no gRPC port.

Sees a global position and home; checks the health that follows from this vehicle's sensors
(local position from the vision-position bit, no GPS so no global-position health, home
received, armable from the pre-arm bit, no magnetometer); uploads a two-waypoint mission in
global coordinates a few decimetres north of home with the `mission` plugin and reads it back;
arms, starts it, follows `mission_progress` to the end, then `hold` and `return_to_launch`,
and prints the flight modes seen. Every wait is bounded (and a watchdog ends the whole
session); any failure exits non-zero with a message; `OK` at the end.
"""
import math
import os
import queue
import sys
import threading

from mavsdk.component_type import ComponentType
from mavsdk.connection_result import ConnectionResult
from mavsdk.mavsdk import Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan
from mavsdk.plugins.telemetry import FlightMode, Telemetry

TIMEOUT = 20.0
# The whole session, whatever a blocking MAVSDK call does.
SESSION_LIMIT = 100.0
# Metres per degree of latitude (the waypoints are a few decimetres from home).
M_PER_DEG_LAT = 111_195.0
NORTH_M = (0.4, 0.8)


def fail(why):
    print(f"FAIL: {why}", flush=True)
    os._exit(1)


def watchdog():
    fail(f"the session did not end within {SESSION_LIMIT} s")


def stream(subscribe):
    """A queue fed by a MAVSDK subscription's callback."""
    q = queue.Queue()
    subscribe(lambda value, _user_data: q.put(value))
    return q


def wait(q, what, condition=lambda v: True, timeout=TIMEOUT, seen=None):
    """The first value of `q` that meets `condition` within `timeout` s."""
    end = threading.Event()
    timer = threading.Timer(timeout, end.set)
    timer.start()
    try:
        while not end.is_set():
            try:
                value = q.get(timeout=0.5)
            except queue.Empty:
                continue
            if seen is not None:
                seen(value)
            if condition(value):
                return value
    finally:
        timer.cancel()
    fail(f"no {what} within {timeout} s")


def call(what, f, *args):
    """A blocking MAVSDK call (bounded by MAVSDK's own timeouts and the watchdog)."""
    try:
        return f(*args)
    except Exception as e:  # MAVSDK raises its plugin's error with the result in it
        fail(f"{what}: {e}")


class Modes:
    """The flight modes seen, in order, each change once."""

    def __init__(self, telemetry):
        self.q = stream(telemetry.subscribe_flight_mode)
        self.seen = []

    def note(self, mode):
        if not self.seen or self.seen[-1] != mode:
            self.seen.append(mode)

    def wait_for(self, mode):
        wait(self.q, f"flight mode {mode.name} (seen {self.names()})", lambda m: m == mode,
             seen=self.note)

    def names(self):
        return " ".join(m.name for m in self.seen)


def on_the_stand(telemetry):
    """A global position, home, and the health this vehicle's sensors support."""
    position = wait(stream(telemetry.subscribe_position), "global position",
                    lambda p: math.isfinite(p.latitude_deg) and math.isfinite(p.longitude_deg))
    home = wait(stream(telemetry.subscribe_home), "home",
                lambda h: math.isfinite(h.latitude_deg) and math.isfinite(h.longitude_deg))
    print(f"position {position.latitude_deg:.7f} {position.longitude_deg:.7f} "
          f"{position.absolute_altitude_m:.2f} m; home {home.latitude_deg:.7f} "
          f"{home.longitude_deg:.7f} {home.absolute_altitude_m:.2f} m", flush=True)
    if abs(position.latitude_deg - home.latitude_deg) > 1e-4:
        fail(f"position {position} far from home {home}")
    expected = {
        "is_local_position_ok": True,  # SYS_STATUS: vision position present and healthy
        "is_global_position_ok": False,  # MAVSDK reads it from the GPS bit: no GPS here
        "is_home_position_ok": True,  # HOME_POSITION received
        "is_armable": True,  # SYS_STATUS: the pre-arm check passes (the estimator runs)
        "is_magnetometer_calibration_ok": False,  # no magnetometer
        "is_gyrometer_calibration_ok": True,
        "is_accelerometer_calibration_ok": True,
    }
    last = []

    def matches(health):
        last[:] = [health]
        return all(getattr(health, k) == v for k, v in expected.items())

    wait(stream(telemetry.subscribe_health), f"health {expected} (last {last})", matches)
    print("health: local position ok, global position not (no GPS), home ok, armable, "
          "no magnetometer", flush=True)
    return home


def mission_items(home):
    return [MissionItem(latitude_deg=home.latitude_deg + north / M_PER_DEG_LAT,
                        longitude_deg=home.longitude_deg, relative_altitude_m=0.0,
                        is_fly_through=False, acceptance_radius_m=0.1)
            for north in NORTH_M]


def upload(mission, home):
    """Two waypoints in global coordinates north of home, uploaded and read back."""
    items = mission_items(home)
    call("upload_mission", mission.upload_mission, MissionPlan(items))
    back = call("download_mission", mission.download_mission).mission_items
    if len(back) != len(items):
        fail(f"downloaded {len(back)} items of {len(items)}")
    for sent, got in zip(items, back):
        if abs(sent.latitude_deg - got.latitude_deg) > 2e-7 or \
                abs(sent.longitude_deg - got.longitude_deg) > 2e-7:
            fail(f"downloaded {got}, uploaded {sent}")
    print("mission: " + ", ".join(f"{i.latitude_deg:.7f} {i.longitude_deg:.7f}" for i in back)
          + f" ({len(back)} waypoints, global, uploaded and read back)", flush=True)


def fly(mission, action, modes):
    """Arm, start, follow the progress to the end; hold; return to launch."""
    progress = stream(mission.subscribe_mission_progress)
    call("arm", action.arm)
    modes.wait_for(FlightMode.HOLD)
    call("start_mission", mission.start_mission)
    modes.wait_for(FlightMode.MISSION)
    steps = []

    def note(p):
        step = f"{p.current}/{p.total}"
        if not steps or steps[-1] != step:
            steps.append(step)
            print(f"progress {step}", flush=True)

    wait(progress, f"mission progress 2/2 (seen {steps})",
         lambda p: p.total == 2 and p.current == 2, seen=note)
    if call("is_mission_finished", mission.is_mission_finished) is not True:
        fail("mission not finished at 2/2")
    modes.wait_for(FlightMode.HOLD)
    call("hold", action.hold)
    modes.wait_for(FlightMode.HOLD)
    call("return_to_launch", action.return_to_launch)
    modes.wait_for(FlightMode.RETURN_TO_LAUNCH)
    # Back at the launch point the vehicle holds there.
    modes.wait_for(FlightMode.HOLD)
    print(f"progress: {' '.join(steps)}", flush=True)


def main():
    port = int(sys.argv[1])
    timer = threading.Timer(SESSION_LIMIT, watchdog)
    timer.daemon = True
    timer.start()
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    url = f"udpout://127.0.0.1:{port}"
    result = mavsdk.add_any_connection(url)
    if result != ConnectionResult.SUCCESS:
        fail(f"add_any_connection({url}): {result}")
    system = mavsdk.first_autopilot(TIMEOUT)
    if system is None:
        fail(f"no autopilot at {url} within {TIMEOUT} s")
    print(f"connected: MAVSDK {mavsdk.version()} to {url}, autopilot "
          f"{system.autopilot_type().name}", flush=True)
    telemetry, action, mission = Telemetry(system), Action(system), Mission(system)
    modes = Modes(telemetry)
    modes.wait_for(FlightMode.READY)
    home = on_the_stand(telemetry)
    upload(mission, home)
    fly(mission, action, modes)
    print(f"modes: {modes.names()}", flush=True)
    print("OK", flush=True)
    # MAVSDK's threads are not waited for.
    os._exit(0)


if __name__ == "__main__":
    main()
