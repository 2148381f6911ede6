"""A PX4 in pymavlink whose pilot takes over, for `tfdqn sitl firmware` to
fly in real time: written apart from the project's vehicle, it plays the
autopilot and the pilot with a ground station.

The flight, each stage ended by work done (setpoints, telemetry samples),
never by a grace period:
1. set-up and offboard as the firmware asks; 20 tracking setpoints;
2. a failsafe (AUTO.LOITER, MAV_STATE_CRITICAL): the firmware may take the
   vehicle back, and is let; 20 tracking setpoints;
3. the pilot lands (AUTO.LAND, no failsafe): 90 telemetry samples (3 s of
   the autopilot's clock), counting the firmware's offboard requests;
4. the pilot hands the vehicle back (OFFBOARD): 20 tracking setpoints;
5. the pilot returns to launch (AUTO.RTL): 90 samples, requests counted.

Usage: pilot.py SECONDS (the most the whole flight may take)

Prints `listening PORT` first, then one JSON summary.
"""

import json
import os
import socket
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mav = mavutil.mavlink
deadline = time.monotonic() + float(sys.argv[1])
LOITER = 4 << 16 | 3 << 24
LAND = 4 << 16 | 6 << 24
RTL = 4 << 16 | 5 << 24
OFFBOARD = 6 << 16
POSCTL = 3 << 16
SETPOINTS = 20
SAMPLES = 90

sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sock.bind(("127.0.0.1", 0))
port = sock.getsockname()[1]
sock.close()
conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1)
print(f"listening {port}", flush=True)

boot = time.monotonic()
pos = [50.0, 50.0, 20.0]  # east, north, up
armed = False
mode = POSCTL
failsafe = False
stage = "setup"
count = 0  # setpoints or samples in the current stage
summary = {
    "stages": [],
    "requests_after_land": 0,
    "requests_after_rtl": 0,
    "setpoints_while_landing": 0,
    "retaken_after_failsafe": False,
}
next_hb = next_pos = 0.0


def heartbeat():
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
    status = mav.MAV_STATE_CRITICAL if failsafe else mav.MAV_STATE_ACTIVE
    conn.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, base, mode, status)


def enter(name, new_mode, in_failsafe=False):
    global stage, count, mode, failsafe
    stage, count, mode, failsafe = name, 0, new_mode, in_failsafe
    summary["stages"].append(name)
    heartbeat()


while stage != "done" and time.monotonic() < deadline:
    now = time.monotonic()
    if now >= next_hb:
        next_hb = now + 0.5
        heartbeat()
    if now >= next_pos:
        next_pos = now + 1 / 30
        t = int((now - boot) * 1000)
        conn.mav.local_position_ned_send(t, pos[1], pos[0], -pos[2], 0, 0, 0)
        if stage in ("pilot_land", "pilot_rtl"):
            count += 1
            if count >= SAMPLES:
                if stage == "pilot_land":
                    enter("handed_back", OFFBOARD)
                else:
                    stage = "done"
    msg = conn.recv_match(blocking=True, timeout=0.005)
    if msg is None:
        continue
    kind = msg.get_type()
    if kind == "COMMAND_LONG":
        c, result = msg.command, mav.MAV_RESULT_ACCEPTED
        if c == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            armed = msg.param1 == 1.0
        elif c == mav.MAV_CMD_NAV_TAKEOFF:
            mode = LOITER
        elif c == mav.MAV_CMD_DO_SET_MODE:
            if stage == "pilot_land":
                summary["requests_after_land"] += 1
                result = mav.MAV_RESULT_TEMPORARILY_REJECTED
            elif stage == "pilot_rtl":
                summary["requests_after_rtl"] += 1
                result = mav.MAV_RESULT_TEMPORARILY_REJECTED
            elif stage == "setup":
                enter("tracking", OFFBOARD)
            elif stage == "failsafe":
                summary["retaken_after_failsafe"] = True
                enter("retaken", OFFBOARD)
        else:
            result = mav.MAV_RESULT_UNSUPPORTED
        conn.mav.command_ack_send(c, result)
        heartbeat()
    elif kind == "MISSION_REQUEST_LIST":
        conn.mav.mission_count_send(msg.get_srcSystem(), msg.get_srcComponent(), 0, msg.mission_type)
    elif kind == "SET_POSITION_TARGET_LOCAL_NED":
        if stage == "pilot_land":
            summary["setpoints_while_landing"] += 1
        if mode == OFFBOARD:
            count += 1
            if count >= SETPOINTS:
                if stage == "tracking":
                    enter("failsafe", LOITER, in_failsafe=True)
                elif stage == "retaken":
                    enter("pilot_land", LAND)
                elif stage == "handed_back":
                    enter("pilot_rtl", RTL)

summary["finished"] = stage == "done"
print(json.dumps(summary), flush=True)
