"""Mirrors MAVSDK-Python's examples/geofence.py: home, 1 s, upload an inclusion square of ±0.0001° around home
and the dummy radius-0 inclusion circle at (0, 0) the example always sends."""

import asyncio

from mavsdk.geofence import Circle, FenceType, GeofenceData, Point, Polygon

from _connect import connect


async def run():
    drone = await connect()
    print("Fetching home location coordinates...")
    async for terrain_info in drone.telemetry.home():
        latitude = terrain_info.latitude_deg
        longitude = terrain_info.longitude_deg
        break
    await asyncio.sleep(1)
    p1 = Point(latitude - 0.0001, longitude - 0.0001)
    p2 = Point(latitude + 0.0001, longitude - 0.0001)
    p3 = Point(latitude + 0.0001, longitude + 0.0001)
    p4 = Point(latitude - 0.0001, longitude + 0.0001)
    polygon = Polygon([p1, p2, p3, p4], FenceType.INCLUSION)
    circle = Circle(Point(0, 0), 0, FenceType.INCLUSION)
    print("Uploading geofence...")
    await drone.geofence.upload_geofence(GeofenceData([polygon], [circle]))
    print("Geofence uploaded!")


asyncio.run(run())
