"""MAVSDK (the native `mavsdk` binding, pinned in setup.sh) downloads a
real city's fence from `tfdqn sitl vehicle --remote 127.0.0.1:PORT` with
its geofence plugin: the arena as one inclusion polygon of four corners,
and every building over a polygon as an exclusion polygon, over the
city's bounding box (each polygon's own box meets it: a building the
window cuts is kept whole).

Usage: mavsdk_fence.py PORT SOUTH,WEST,NORTH,EAST POLYGONS

Prints one JSON object per step ({"step", "ok", "detail"}); exits 1 at the
first failed step. Every wait is bounded.
"""

import sys
import time

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.geofence import FenceType, Geofence
from peer_steps import report

TIMEOUT_S = 10.0


def main():
    port, bbox, expected = int(sys.argv[1]), sys.argv[2], int(sys.argv[3])
    south, west, north, east = (float(v) for v in bbox.split(","))
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    result = mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
    system = mavsdk.first_autopilot(TIMEOUT_S)
    report("connect", system is not None, str(result))
    t0 = time.time()
    try:
        data, err = Geofence(system).download_geofence(), None
    except Exception as e:  # MAVSDK raises its own errors with the result.
        data, err = None, repr(e)
    polygons = data.polygons if data else []
    inclusion = [p for p in polygons if p.fence_type == FenceType.INCLUSION]
    exclusion = [p for p in polygons if p.fence_type == FenceType.EXCLUSION]

    def over(p):
        lats = [v.latitude_deg for v in p.points]
        lons = [v.longitude_deg for v in p.points]
        return min(lats) <= north and max(lats) >= south and min(lons) <= east and max(lons) >= west

    report("geofence", err is None and len(inclusion) == 1 and len(inclusion[0].points) == 4
           and len(exclusion) == expected and all(over(p) and len(p.points) >= 3 for p in exclusion)
           and not data.circles,
           err or {"inclusion": len(inclusion), "inclusion_vertices": [len(p.points) for p in inclusion],
                   "exclusion": len(exclusion), "over_bbox": sum(map(over, exclusion)), "circles": len(data.circles),
                   "vertices": sum(len(p.points) for p in exclusion), "s": round(time.time() - t0, 2)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
