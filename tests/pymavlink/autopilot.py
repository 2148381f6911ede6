"""A foreign autopilot in pymavlink, written apart from the project's own
vehicle, for `tfdqn sitl firmware` to fly: no `TRK_*` parameters, a
global-frame fence placed through HOME_POSITION, telemetry at 30 Hz, a
camera stamping 3 ms before the position, a NaN position sample, and a
reboot in flight (the boot clock starts over).

Usage: autopilot.py px4|ardupilot SECONDS [KEY_HEX]

With KEY_HEX, pymavlink signs every frame with that secret and refuses
unsigned or badly signed ones (MAVLink 2 signing); the summary then says
how many of the firmware's frames verified.

Prints `listening PORT` first (the UDP port the firmware must connect to),
then, after SECONDS, one JSON summary of what the firmware did.
"""

import json
import math
import os
import socket
import sys
import time

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402

mav = mavutil.mavlink
flavour, seconds = sys.argv[1], float(sys.argv[2])
key = bytes.fromhex(sys.argv[3]) if len(sys.argv) > 3 else None
PX4_OFFBOARD = 6
COPTER_GUIDED = 4
HOME = (473_977_420, 85_455_940)  # degE7
SIDE_M = 100.0
R = 6_378_137.0

# Bind first, so the port can be printed before the firmware starts.
sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sock.bind(("127.0.0.1", 0))
port = sock.getsockname()[1]
sock.close()
conn = mavutil.mavlink_connection(
    f"udpin:127.0.0.1:{port}", source_system=1, source_component=1
)
if key is not None:
    conn.setup_signing(key, sign_outgoing=True)
print(f"listening {port}", flush=True)


def global_of(east_m, north_m):
    lat0 = math.radians(HOME[0] * 1e-7)
    lat = HOME[0] + round(math.degrees(north_m / R) * 1e7)
    lon = HOME[1] + round(math.degrees(east_m / (R * math.cos(lat0))) * 1e7)
    return lat, lon


# The fence: the arena's corners, and one no-fly circle (PX4 gives no height).
corners = [(0, 0), (SIDE_M, 0), (SIDE_M, SIDE_M), (0, SIDE_M)]
fence = [(mav.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, e, n, 4.0) for e, n in corners]
fence.append((mav.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 70.0, 50.0, 6.0))

start = time.monotonic()
boot = start
pos = [50.0, 50.0, 20.0]  # world frame: east, north, up
target = [58.0, 52.0, 0.0]
armed = guided = False
setpoint = None
seen = {
    "arms": 0,
    "mode_requests": [],
    "home_requested": 0,
    "fence_acks": 0,
    "setpoints": 0,
    "tracking_setpoints": 0,
    "bad_setpoints": 0,
    "min_alt": 1e9,
    "max_alt": -1e9,
    "max_step_m": 0.0,
    "decisions_before_reboot": 0,
    "tracking_s_before_reboot": 0.0,
    "rebooted": False,
    "arms_after_reboot": 0,
}
last_sp_pos = None
guided_at = None
next_hb = next_pos = 0.0
nan_sent = False
REBOOT_AT = seconds * 0.55


def boot_ms():
    return int((time.monotonic() - boot) * 1000)


def heartbeat():
    base = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if armed:
        base |= mav.MAV_MODE_FLAG_SAFETY_ARMED
    if flavour == "px4":
        ap, custom = mav.MAV_AUTOPILOT_PX4, (PX4_OFFBOARD << 16 if guided else 4 << 16 | 3 << 24)
    else:
        ap, custom = mav.MAV_AUTOPILOT_ARDUPILOTMEGA, (COPTER_GUIDED if guided else 0)
    conn.mav.heartbeat_send(mav.MAV_TYPE_QUADROTOR, ap, base, custom, mav.MAV_STATE_ACTIVE)


def ack(cmd, result=mav.MAV_RESULT_ACCEPTED):
    conn.mav.command_ack_send(cmd, result)


while time.monotonic() - start < seconds:
    now = time.monotonic() - start
    if not seen["rebooted"] and now > REBOOT_AT:
        # Power cycle: the clock starts over, disarmed, not guided.
        seen["rebooted"] = True
        boot = time.monotonic()
        armed = guided = False
        setpoint = None
    if now >= next_hb:
        next_hb = now + 1.0
        heartbeat()
    if now >= next_pos:
        next_pos = now + 1 / 30
        t = boot_ms()
        if setpoint is not None and armed:
            # Fly toward the setpoint at 2 m per 100 ms.
            for i in range(3):
                d = setpoint[i] - pos[i]
                step = 2.0 / 3.0
                pos[i] += max(-step, min(step, d))
        rel = [target[0] - pos[0], target[1] - pos[1], target[2] - pos[2]]
        conn.mav.srcComponent = 100
        conn.mav.landing_target_send(
            max(t - 3, 0) * 1000, 0, mav.MAV_FRAME_LOCAL_OFFSET_NED, 0, 0, 0, 0, 0,
            rel[1], rel[0], -rel[2], [1, 0, 0, 0], 0, 1,
        )
        conn.mav.srcComponent = 1
        if not nan_sent and now > seconds * 0.3:
            nan_sent = True
            conn.mav.local_position_ned_send(t, float("nan"), 0.0, -20.0, 0, 0, 0)
        else:
            conn.mav.local_position_ned_send(t, pos[1], pos[0], -pos[2], 0, 0, 0)
    msg = conn.recv_match(blocking=True, timeout=0.005)
    if msg is None:
        continue
    kind = msg.get_type()
    if kind == "COMMAND_LONG":
        c = msg.command
        if c == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            armed = msg.param1 == 1.0
            seen["arms"] += 1
            if seen["rebooted"]:
                seen["arms_after_reboot"] += 1
            ack(c)
        elif c == mav.MAV_CMD_NAV_TAKEOFF:
            ack(c, mav.MAV_RESULT_ACCEPTED if armed else mav.MAV_RESULT_DENIED)
        elif c == mav.MAV_CMD_DO_SET_MODE:
            seen["mode_requests"].append([msg.param1, msg.param2])
            wanted = PX4_OFFBOARD if flavour == "px4" else COPTER_GUIDED
            ok = int(msg.param2) == wanted
            if ok and not guided and not seen["rebooted"]:
                guided_at = now
            guided = guided or ok
            ack(c, mav.MAV_RESULT_ACCEPTED if ok else mav.MAV_RESULT_DENIED)
            heartbeat()
        elif c == mav.MAV_CMD_REQUEST_MESSAGE and int(msg.param1) == 242:
            seen["home_requested"] += 1
            ack(c)
            conn.mav.home_position_send(HOME[0], HOME[1], 0, 0.0, 0.0, 0.0, [1, 0, 0, 0], 0, 0, 0)
        else:
            ack(c, mav.MAV_RESULT_UNSUPPORTED)
    elif kind == "MISSION_REQUEST_LIST" and msg.mission_type == mav.MAV_MISSION_TYPE_FENCE:
        conn.mav.mission_count_send(msg.get_srcSystem(), msg.get_srcComponent(), len(fence), mav.MAV_MISSION_TYPE_FENCE)
    elif kind == "MISSION_REQUEST_INT" and msg.mission_type == mav.MAV_MISSION_TYPE_FENCE:
        cmd, e, n, p1 = fence[msg.seq]
        lat, lon = global_of(e, n)
        conn.mav.mission_item_int_send(
            msg.get_srcSystem(), msg.get_srcComponent(), msg.seq,
            mav.MAV_FRAME_GLOBAL, cmd, 0, 0, p1, 0, 0, 0, lat, lon, 0.0,
            mav.MAV_MISSION_TYPE_FENCE,
        )
    elif kind == "MISSION_ACK":
        seen["fence_acks"] += 1
    elif kind == "SET_POSITION_TARGET_LOCAL_NED":
        sp = [msg.y, msg.x, -msg.z]
        seen["setpoints"] += 1
        finite = all(math.isfinite(v) for v in sp)
        inside = finite and 0 <= sp[0] <= SIDE_M and 0 <= sp[1] <= SIDE_M and 5.0 <= sp[2] <= 40.0
        if not inside:
            seen["bad_setpoints"] += 1
            continue
        if guided:
            seen["tracking_setpoints"] += 1
            seen["min_alt"] = min(seen["min_alt"], sp[2])
            seen["max_alt"] = max(seen["max_alt"], sp[2])
            if last_sp_pos is not None:
                seen["max_step_m"] = max(seen["max_step_m"], max(abs(a - b) for a, b in zip(sp, last_sp_pos)))
            last_sp_pos = sp
            if not seen["rebooted"] and guided_at is not None:
                seen["decisions_before_reboot"] += 1
                seen["tracking_s_before_reboot"] = now - guided_at
        setpoint = sp

if key is not None:
    sig = conn.mav.signing
    seen["signing"] = {
        "good": sig.goodsig_count,
        "bad": sig.badsig_count,
        "unsigned": sig.unsigned_count,
        "rejected": sig.reject_count,
    }
print(json.dumps(seen), flush=True)
