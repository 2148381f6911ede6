"""MAVProxy (pinned in setup.sh), non-interactively, against `tfdqn sitl
vehicle`: it connects, fetches and lists the parameters (MAVFTP is refused
at once, so it falls back to the parameter protocol), sets a writable one,
is refused a read-only one, downloads the fence (latitude and longitude,
the arena's corners and one circle per building), uploads a mission and
lists it back, sends the fence back (accepted) and a changed one
(refused), arms, and flies a body-frame position and velocity setpoint in
offboard.

Usage: mavproxy_session.py HOST:PORT WORKDIR

MAVProxy reads its commands from a pipe; this script writes them one at a
time and waits (bounded) for MAVProxy's own output. Prints one JSON object
per step ({"step", "ok", "detail"}); exits 1 at the first failed step.
"""

import os
import sys
import time

from peer_steps import MavProxy, report

TIMEOUT_S = 10.0


def main():
    addr, workdir = sys.argv[1], sys.argv[2]
    mp = MavProxy(addr, workdir, "param,fence,arm,mode,ftp,cmdlong,wp", TIMEOUT_S)
    seen, expect, send = mp.seen, mp.expect, mp.send

    with mp.session():
        t0 = time.time()
        report("connect", expect(r"Detected vehicle 1:1") is not None)
        m = expect(r"Received (\d+) parameters")
        report("param_fetch", m is not None and int(m.group(1)) >= 11,
               {"count": m and int(m.group(1)), "s": round(time.time() - t0, 2)})
        send("param show TRK_STEP_M")
        m = expect(r"TRK_STEP_M\s+([-\d.]+)")
        report("param_list", m is not None and float(m.group(1)) == 2.0, m and m.group(0))
        send("param set COM_OF_LOSS_T 2.5")
        time.sleep(1.0)
        send("param show COM_OF_LOSS_T")
        m = expect(r"COM_OF_LOSS_T\s+([-\d.]+)")
        report("param_set", m is not None and float(m.group(1)) == 2.5, m and m.group(0))
        send("param set TRK_STEP_M 3")
        time.sleep(1.0)
        send("param show TRK_STEP_M")
        m = expect(r"TRK_STEP_M\s+([-\d.]+)")
        report("param_set_read_only_refused", m is not None and float(m.group(1)) == 2.0, m and m.group(0))
        send("fence list")
        items = []
        deadline = time.time() + TIMEOUT_S
        while len(items) < 7 and time.time() < deadline:
            m = expect(r"^(500[14]) \d+ ([-\d.]+) ([-\d.]+) ([-\d.]+) p1=([-\d.]+)", 1.0)
            if m:
                items.append([float(g) for g in m.groups()])
        circles = [i for i in items if i[0] == 5004]
        report("fence_list", len(items) == 7 and len(circles) == 3
               and all(abs(i[1] - 47.398) < 0.01 and abs(i[2] - 8.546) < 0.01 for i in items),
               {"items": len(items), "circles": [{"lat": c[1], "lon": c[2], "height_m": c[3], "radius_m": c[4]}
                                                 for c in circles]})
        # A mission up (QGC WPL 110) and down again; the fence sent back as
        # downloaded is accepted, one with a building moved is refused.
        with open(os.path.join(workdir, "mission.txt"), "w") as f:
            f.write("QGC WPL 110\n")
            for k, (lat, lon) in enumerate([(47.3980, 8.5460), (47.3982, 8.5462), (47.3984, 8.5460)]):
                f.write(f"{k}\t0\t3\t16\t0\t0\t0\t0\t{lat}\t{lon}\t20\t1\n")
        send("wp load mission.txt")
        sent = expect(r"Sent all 3 waypoints")
        time.sleep(0.5)
        send("wp list")
        listed = expect(r"Saved 3 waypoints")
        report("mission_upload", sent is not None and listed is not None, listed and listed.group(0))
        send("fence save fence.txt")
        saved = expect(r"Saved 7 ")
        with open(os.path.join(workdir, "fence.txt")) as f:
            fence_lines = f.read().splitlines()
        send("fence load fence.txt")
        back = expect(r"Sent all 7 ")
        # Saved to 10⁻⁶ degrees (about 0.1 m), still the world's fence.
        refused_back = expect(r"Fence refused", 2.0)
        moved = [line.split("\t") for line in fence_lines]
        # The first circle's radius (param1) one metre larger.
        circle = next(i for i, f in enumerate(moved) if len(f) > 4 and f[3] == "5004")
        moved[circle][4] = str(float(moved[circle][4]) + 1.0)
        with open(os.path.join(workdir, "fence-moved.txt"), "w") as f:
            f.write("\n".join("\t".join(x) for x in moved) + "\n")
        send("fence load fence-moved.txt")
        refused = expect(r"Fence refused: item (\d+) is not the world's")
        report("fence_upload", saved is not None and back is not None and refused_back is None
               and refused is not None and int(refused.group(1)) == int(moved[circle][0]),
               {"sent_back_refused": refused_back and refused_back.group(0), "changed": refused and refused.group(0)})
        send("arm throttle")
        report("arm", expect(r"COMPONENT_ARM_DISARM: ACCEPTED") is not None and expect(r"^ARMED") is not None)
        # MAVProxy's `position` (SET_POSITION_TARGET_LOCAL_NED in
        # MAV_FRAME_BODY_NED, as PX4 takes it): the vehicle keeps it, so
        # offboard (asked with `long DO_SET_MODE`, MAVProxy's `mode` being
        # ArduPilot's names) is accepted; `velocity` flies on in offboard.
        for _ in range(3):
            send("position 0 0 0")
            time.sleep(0.2)
        send("long DO_SET_MODE 1 6")
        accepted = expect(r"DO_SET_MODE: ACCEPTED")
        send("velocity 0 -2 0")
        time.sleep(1.0)
        refused = [line for line in seen if "Setpoint refused" in line]
        report("body_frame_offboard", accepted is not None and not refused, {"refused": refused})
        mp.exit()
    return 0


if __name__ == "__main__":
    sys.exit(main())
