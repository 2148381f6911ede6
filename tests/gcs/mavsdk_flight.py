"""MAVSDK (the native `mavsdk` binding, pinned in setup.sh) against
`tfdqn sitl vehicle --rate 10 --remote 127.0.0.1:PORT`: it listens on PORT
(udpin, like a ground station waiting for PX4's `-o` stream), reads the
version, position (on the ground, 0 m above home), home, attitude, landed
state and battery, reads and sets an INT32 parameter, arms, takes off
(AUTO.TAKEOFF climbing from 0 m, then HOLD), starts offboard after one
setpoint, flies 20 m south (clear of paper-n3's buildings) never faster
than the vehicle's speed limit, flies a velocity setpoint west, an
acceleration setpoint north and a position with velocity and acceleration
feed-forward, goes to a place with `goto_location`, lands (down to 0 m),
sees the vehicle disarm, and arms, takes off to a takeoff altitude it set
and lands once more in the same session.

Usage: mavsdk_flight.py PORT XY_VEL_MAX_M_S

Prints one JSON object per step ({"step", "ok", "detail"}); exits 1 at the
first failed step. Every wait is bounded.
"""

import math
import sys
import time

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.info import Info
from mavsdk.plugins.offboard import AccelerationNed, Offboard, PositionNedYaw, VelocityNedYaw
from mavsdk.plugins.param import Param
from mavsdk.plugins.telemetry import FlightMode, LandedState, Telemetry
from peer_steps import report

TIMEOUT_S = 10.0


def until(cond, timeout=TIMEOUT_S, every=0.05):
    deadline = time.time() + timeout
    while time.time() < deadline:
        v = cond()
        if v:
            return v
        time.sleep(every)
    return None


def attempt(f):
    try:
        return f(), None
    except Exception as e:  # MAVSDK raises its own errors with the result.
        return None, repr(e)


def main():
    port = int(sys.argv[1])
    limit = float(sys.argv[2])
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    result = mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = mavsdk.first_autopilot(TIMEOUT_S)
    report("connect", system is not None, str(result))
    info, telemetry, action, offboard = Info(system), Telemetry(system), Action(system), Offboard(system)

    version, err = attempt(info.get_version)
    report("version", version is not None and version.flight_sw_major == 1,
           err or {"flight_sw": f"{version.flight_sw_major}.{version.flight_sw_minor}.{version.flight_sw_patch}"})

    pos = until(lambda: (p := telemetry.position()) and math.isfinite(p.latitude_deg) and p)
    # On the ground: at home's altitude.
    report("position", pos is not None and abs(pos.latitude_deg - 47.3977) < 0.01 and abs(pos.relative_altitude_m) < 0.01,
           pos and {"lat": pos.latitude_deg, "lon": pos.longitude_deg, "rel_alt_m": pos.relative_altitude_m})
    home = until(lambda: (h := telemetry.home()) and math.isfinite(h.latitude_deg) and h)
    report("home", home is not None and abs(home.relative_altitude_m) < 0.01,
           home and {"lat": home.latitude_deg, "lon": home.longitude_deg, "abs_alt_m": home.absolute_altitude_m})
    att = telemetry.attitude_euler()
    report("attitude", att is not None and att.timestamp_us > 0,
           {"roll": att.roll_deg, "pitch": att.pitch_deg, "yaw": att.yaw_deg, "t_us": att.timestamp_us})
    landed = until(lambda: telemetry.landed_state() == LandedState.ON_GROUND)
    report("landed_state", landed, str(telemetry.landed_state()))
    health = until(lambda: (h := telemetry.health()) and h.is_armable and h.is_global_position_ok and h.is_home_position_ok and h)
    report("health", health is not None, str(telemetry.health()))

    battery = until(lambda: (b := telemetry.battery()) and b.remaining_percent > 0 and b)
    # MAVSDK gives 0-100 (older releases 0-1): a full simulated pack either way.
    report("battery", battery is not None and battery.remaining_percent in (1.0, 100.0) and battery.voltage_v > 16.0,
           battery and {"remaining": battery.remaining_percent, "voltage_v": battery.voltage_v})

    # COM_OBL_RC_ACT, an INT32 (PX4's byte-for-byte encoding): 5 (hold),
    # set to 4 (land) and back.
    param = Param(system)
    first, err = attempt(lambda: param.get_param_int("COM_OBL_RC_ACT"))
    _, err_set = attempt(lambda: param.set_param_int("COM_OBL_RC_ACT", 4))
    changed, _ = attempt(lambda: param.get_param_int("COM_OBL_RC_ACT"))
    attempt(lambda: param.set_param_int("COM_OBL_RC_ACT", 5))
    report("param_int", first == 5 and changed == 4 and err is None and err_set is None,
           {"read": first, "after_set": changed, "error": err or err_set})

    _, err = attempt(action.arm)
    report("arm", err is None and until(telemetry.armed), err)

    # Takeoff: AUTO.TAKEOFF climbs from the ground to the world's start
    # level no faster than the climb limit (MPC_Z_VEL_MAX_UP, 3 m/s), then
    # holds there.
    _, err = attempt(action.takeoff)
    saw_takeoff = until(lambda: telemetry.flight_mode() == FlightMode.TAKEOFF)
    climb = []
    deadline = time.time() + 3 * TIMEOUT_S
    while time.time() < deadline and telemetry.flight_mode() != FlightMode.HOLD:
        climb.append(-telemetry.position_velocity_ned().velocity.down_m_s)
        time.sleep(0.05)
    top_alt = telemetry.position().relative_altitude_m
    report("takeoff", err is None and saw_takeoff and telemetry.flight_mode() == FlightMode.HOLD and top_alt > 5.0
           and max(climb, default=0.0) <= 3.0 + 1e-3 and telemetry.landed_state() == LandedState.IN_AIR,
           {"error": err, "top_rel_alt_m": top_alt, "fastest_climb_m_s": max(climb, default=None)})

    start = telemetry.position_velocity_ned().position
    offboard.set_position_ned(PositionNedYaw(start.north_m, start.east_m, start.down_m, 0.0))
    _, err = attempt(offboard.start)
    report("offboard", err is None and until(offboard.is_active), err)

    # 20 m south: the multicopter (real time's default dynamics) accelerates
    # within its jerk and acceleration limits, cruises no faster than its
    # horizontal limit (the vehicle's MPC_XY_VEL_MAX, argv[2]) and brakes
    # onto the setpoint.
    target_north = start.north_m - 20.0
    offboard.set_position_ned(PositionNedYaw(target_north, start.east_m, start.down_m, 0.0))
    speeds = []
    began = time.time()
    arrived = None
    deadline = began + 3 * TIMEOUT_S
    while time.time() < deadline:
        pv = telemetry.position_velocity_ned()
        speeds.append(math.hypot(pv.velocity.north_m_s, pv.velocity.east_m_s))
        if abs(pv.position.north_m - target_north) < 0.05 and speeds[-1] < 0.05:
            arrived = pv.position
            break
        time.sleep(0.02)
    moved = start.north_m - (arrived.north_m if arrived else telemetry.position_velocity_ned().position.north_m)
    top = max(speeds)
    report("fly_20m", arrived is not None and top <= limit * 1.0001 and top > 1.0,
           {"moved_m": moved, "max_reported_m_s": top, "limit_m_s": limit, "samples": len(speeds),
            "moving_samples": sum(1 for v in speeds if v > 1.0), "s": time.time() - began})

    # A velocity setpoint (what tracking code sends): 3 m/s west for about
    # 2 s, then zero; MAVSDK streams it, so no failsafe comes.
    here = telemetry.position_velocity_ned().position
    offboard.set_velocity_ned(VelocityNedYaw(0.0, -3.0, 0.0, 0.0))
    time.sleep(2.0)
    offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    stopped = until(lambda: math.hypot(*(lambda v: (v.north_m_s, v.east_m_s))(telemetry.position_velocity_ned().velocity)) < 0.05)
    there = telemetry.position_velocity_ned().position
    west = here.east_m - there.east_m
    report("velocity", stopped and 3.0 < west < 12.0 and abs(there.north_m - here.north_m) < 0.5 and offboard.is_active(),
           {"west_m": west, "north_drift_m": there.north_m - here.north_m})

    # An acceleration setpoint: 1 m/s² north for about 2 s; the vehicle's
    # speed grows with it. Then zero velocity stops it.
    here = telemetry.position_velocity_ned().position
    offboard.set_acceleration_ned(AccelerationNed(1.0, 0.0, 0.0))
    time.sleep(2.0)
    north_speed = telemetry.position_velocity_ned().velocity.north_m_s
    offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    stopped = until(lambda: math.hypot(*(lambda v: (v.north_m_s, v.east_m_s))(telemetry.position_velocity_ned().velocity)) < 0.05)
    there = telemetry.position_velocity_ned().position
    report("acceleration", stopped and 1.0 < north_speed < 3.0 and there.north_m - here.north_m > 1.0 and offboard.is_active(),
           {"north_m_s_after_2s": north_speed, "north_m": there.north_m - here.north_m})

    # A position 5 m south with velocity and acceleration feed-forward:
    # flown there and settled.
    here = telemetry.position_velocity_ned().position
    goal = here.north_m - 5.0
    offboard.set_position_velocity_acceleration_ned(PositionNedYaw(goal, here.east_m, here.down_m, 0.0),
                                                    VelocityNedYaw(0.0, 0.0, 0.0, 0.0),
                                                    AccelerationNed(0.0, 0.0, 0.0))
    settled = until(lambda: (pv := telemetry.position_velocity_ned()) and abs(pv.position.north_m - goal) < 0.05
                    and abs(pv.velocity.north_m_s) < 0.05 and pv, 3 * TIMEOUT_S)
    report("position_velocity_acceleration", settled is not None,
           {"off_m": (settled.position.north_m if settled else telemetry.position_velocity_ned().position.north_m) - goal})

    # goto_location (DO_REPOSITION): a place 8 m north at the same altitude.
    pos = telemetry.position()
    deg_per_m = 1.0 / 111_320.0
    goal_lat = pos.latitude_deg + 8.0 * deg_per_m
    _, err = attempt(lambda: action.goto_location(goal_lat, pos.longitude_deg, pos.absolute_altitude_m, 0.0))
    arrived = until(lambda: (p := telemetry.position()) and abs(p.latitude_deg - goal_lat) / deg_per_m < 0.1
                    and abs(telemetry.position_velocity_ned().velocity.north_m_s) < 0.05 and p, 3 * TIMEOUT_S)
    report("goto", err is None and arrived is not None,
           {"error": err, "off_m": arrived and (arrived.latitude_deg - goal_lat) / deg_per_m})

    _, err = attempt(action.land)
    # LANDING lasts the whole descent below, so it shows within TIMEOUT_S.
    in_air = until(lambda: telemetry.landed_state() == LandedState.LANDING)
    # Down to the floor at MPC_Z_VEL_MAX_DN (1.5 m/s): 15 m on paper-n3.
    on_ground = until(lambda: telemetry.landed_state() == LandedState.ON_GROUND, 4 * TIMEOUT_S)
    # Landed: back at home's altitude (the floor, then down to the ground).
    landed_alt = telemetry.position().relative_altitude_m
    report("land", err is None and in_air and on_ground and abs(landed_alt) < 0.01,
           {"error": err, "saw_landing": bool(in_air), "landed_rel_alt_m": landed_alt})
    disarmed = until(lambda: not telemetry.armed())
    report("disarm", disarmed, "auto-disarm after COM_DISARM_LAND")

    # The same session again: arm, take off to 5 m above the start level
    # (MIS_TAKEOFF_ALT, which set_takeoff_altitude sets), land.
    start_alt = top_alt
    _, err_alt = attempt(lambda: action.set_takeoff_altitude(start_alt + 5.0))
    _, err = attempt(action.arm)
    armed = err is None and until(telemetry.armed)
    _, err_takeoff = attempt(action.takeoff)
    climbed = until(lambda: abs(telemetry.position().relative_altitude_m - (start_alt + 5.0)) < 0.1, 3 * TIMEOUT_S)
    _, err_land = attempt(action.land)
    on_ground = until(lambda: telemetry.landed_state() == LandedState.ON_GROUND, 4 * TIMEOUT_S)
    error = err_alt or err or err_takeoff or err_land
    report("second_flight", armed and error is None and climbed and on_ground,
           {"error": error, "climbed_to_m": telemetry.position().relative_altitude_m if not climbed else start_alt + 5.0})
    return 0


if __name__ == "__main__":
    sys.exit(main())
