"""Mirrors MAVSDK-Python's examples/mission_import.py: import "example-mission.plan" from the working directory
(the test writes one of the example's shape: takeoff, waypoints, RTL, two rally points), upload the mission,
upload the rally points."""

import asyncio

from _connect import connect


async def run():
    drone = await connect()
    out = await drone.mission_raw.import_qgroundcontrol_mission("example-mission.plan")
    print(f"{len(out.mission_items)} mission items and {len(out.rally_items)} rally items imported.")
    await drone.mission_raw.upload_mission(out.mission_items)
    await drone.mission_raw.upload_rally_points(out.rally_items)
    print("Mission uploaded")


asyncio.run(run())
