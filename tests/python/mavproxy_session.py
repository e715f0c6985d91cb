"""A MAVProxy session against `sitl maneuver --wait-for-gcs --gcs listen:IP:PORT`.

Usage: mavproxy_session.py PORT DIR. Runs MAVProxy (`mavproxy.py` of this venv) connecting out
to the simulator's ground-station port (`--master udpout:127.0.0.1:PORT`, which `sitl` bound
and keeps) with its logs and state in DIR, and gives it its commands on standard input, one at
a time, each after MAVProxy printed the answer to the one before (MAVProxy's `--cmd` runs its
commands at start, before the vehicle is seen, and `--non-interactive` reads no commands at
all). No terminal: MAVProxy reads standard input as it would a typist.

What it shows: the parameters listed through the parameter protocol at once (the vehicle
NAKs MAVFTP), a global mission loaded from a waypoint file and listed back in degrees, the
flight modes changed by name (MAVProxy names modes only for ArduPilot and PX4, so the names
are aliases, given with `--cmd`, of `mode NUMBER` with the vehicle's custom-mode numbers) and
the link without loss. Every wait is bounded; any failure exits non-zero with a message and
MAVProxy's last lines; `OK` at the end.
"""
import os
import queue
import re
import subprocess
import sys
import threading
import time

TIMEOUT = 20.0
# The vehicle's modes (custom_mode in PX4's main/sub layout, docs/architecture.md "Modes").
MODES = {0x01040000: "Ready", 0x03040000: "Hold", 0x04040000: "Mission", 0x05040000: "Return"}
ALIASES = {"Hold": 0x03040000, "Mission": 0x04040000, "Return": 0x05040000}
# The vehicle's default geodetic origin (ArduPilot SITL's CMAC), where it stands.
ORIGIN = (-35.3632621, 149.1652374)
M_PER_DEG_LAT = 111_195.0
NORTH_M = (0.4, 0.8)


class MavProxy:
    """MAVProxy in a child process: commands in, its printed lines out."""

    def __init__(self, port, state_dir):
        mavproxy = os.path.join(os.path.dirname(sys.executable), "mavproxy.py")
        aliases = "; ".join(f"alias add {name} mode {number}" for name, number in ALIASES.items())
        args = [sys.executable, mavproxy, "--master", f"udpout:127.0.0.1:{port}",
                "--state-basedir", state_dir, "--cmd", aliases]
        print("$ " + " ".join(a if " " not in a else f'"{a}"' for a in args[1:]), flush=True)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.process = subprocess.Popen(args, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True, env=env)
        self.lines = queue.Queue()
        self.last = []
        self.modes = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.process.stdout:
            line = line.rstrip("\n")
            # MAVProxy shows the mode in its prompt, written again on every change.
            for number in re.findall(r"Mode\((\d+)\)> ", line):
                name = MODES.get(int(number), f"Mode({number})")
                if not self.modes or self.modes[-1] != name:
                    self.modes.append(name)
            self.lines.put(line)
        self.lines.put(None)

    def send(self, command):
        print(f"> {command}", flush=True)
        self.process.stdin.write(command + "\n")
        self.process.stdin.flush()

    def expect(self, *patterns, timeout=TIMEOUT):
        """The matches of every pattern (in any order) in the lines printed from now on."""
        wanted = {p: re.compile(p) for p in patterns}
        found = {}
        deadline = time.monotonic() + timeout
        while len(found) < len(wanted):
            left = deadline - time.monotonic()
            try:
                line = self.lines.get(timeout=max(left, 0.0)) if left > 0 else None
            except queue.Empty:
                line = None
            if line is None:
                self.fail(f"MAVProxy printed no {[p for p in wanted if p not in found]} "
                          f"within {timeout} s")
            self.last = (self.last + [line])[-30:]
            for p, regex in wanted.items():
                m = regex.search(line)
                if p not in found and m:
                    found[p] = m
        return [found[p] for p in patterns]

    def fail(self, why):
        print(f"FAIL: {why}\n--- MAVProxy's last lines:\n" + "\n".join(self.last), flush=True)
        self.process.kill()
        sys.exit(1)

    def close(self):
        """The end of its input ends MAVProxy (its `exit` command needs `requireexit`)."""
        print("> (end of input)", flush=True)
        self.process.stdin.close()
        try:
            self.process.wait(timeout=TIMEOUT)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()


def write_mission(path):
    """A QGC WPL 110 file: two waypoints north of the origin, relative altitude 0."""
    lines = ["QGC WPL 110"]
    for seq, north in enumerate(NORTH_M):
        lat = ORIGIN[0] + north / M_PER_DEG_LAT
        lines.append("\t".join(str(v) for v in [seq, 0, 3, 16, 0, 0, 0, 0, f"{lat:.7f}",
                                                   f"{ORIGIN[1]:.7f}", 0, 1]))
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
    return [(float(line.split("\t")[8]), float(line.split("\t")[9])) for line in lines[1:]]


def mode(proxy, name):
    """A mode by its alias: acknowledged and shown in MAVProxy's prompt."""
    number = ALIASES[name]
    proxy.send(name)
    proxy.expect(r"DO_SET_MODE: ACCEPTED", rf"Mode\({number}\)> ")


def main():
    port, state_dir = int(sys.argv[1]), sys.argv[2]
    mission = write_mission(os.path.join(state_dir, "mission.txt"))
    proxy = MavProxy(port, state_dir)
    (count,) = proxy.expect(r"Received (\d+) parameters$")
    proxy.send("param show AIR_VC")
    (value,) = proxy.expect(r"AIR_VC\s+(\S+)$")
    print(f"parameters: {count.group(1)} received; AIR_VC {value.group(1)}", flush=True)

    proxy.send(f"wp load {os.path.join(state_dir, 'mission.txt')}")
    proxy.expect(r"Sent all 2 waypoints", r"AP: mission uploaded")
    proxy.send("wp list")
    listed = []
    while len(listed) < len(mission):
        (item,) = proxy.expect(r"\b16 3 (-?\d+\.\d+) (-?\d+\.\d+) ")
        listed.append((float(item.group(1)), float(item.group(2))))
    proxy.expect(r"Saved 2 waypoints")
    for sent, got in zip(mission, listed):
        if abs(sent[0] - got[0]) > 2e-7 or abs(sent[1] - got[1]) > 2e-7:
            proxy.fail(f"wp list {listed}, loaded {mission}")
    print("wp list: " + ", ".join(f"{lat:.7f} {lon:.7f}" for lat, lon in listed)
          + " (degrees)", flush=True)

    proxy.send("arm throttle")
    proxy.expect(r"COMPONENT_ARM_DISARM: ACCEPTED", rf"Mode\({ALIASES['Hold']}\)> ")
    for name in ["Mission", "Hold", "Return"]:
        mode(proxy, name)
    proxy.send("link")
    (link,) = proxy.expect(r"link 1 OK \((\d+) packets, .*, (\d+) lost, ([\d.]+)% loss")
    print(f"link: {link.group(1)} packets, {link.group(2)} lost, {link.group(3)}% loss",
          flush=True)
    if link.group(2) != "0":
        proxy.fail(f"{link.group(2)} packets lost")
    print(f"modes: {' '.join(proxy.modes)}", flush=True)
    proxy.close()
    print("OK", flush=True)


if __name__ == "__main__":
    main()
