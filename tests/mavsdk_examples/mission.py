"""Mirrors MAVSDK-Python's examples/mission.py: three fly-through waypoints at 25 m and 10 m/s, RTL after the
mission, upload, arm, start; ends when the vehicle has been in the air and is on the ground again."""

import asyncio

from mavsdk.mission import MissionItem, MissionPlan

from _connect import connect, wait_for_position

NAN = float("nan")
WAYPOINTS = [(47.398039859999997, 8.5455725400000002), (47.398036222362471, 8.5450146439425509),
             (47.397825620791885, 8.5450092830163271)]


async def print_mission_progress(drone):
    async for mission_progress in drone.mission.mission_progress():
        print(f"Mission progress: {mission_progress.current}/{mission_progress.total}")


async def observe_is_in_air(drone, running_tasks):
    was_in_air = False
    async for is_in_air in drone.telemetry.in_air():
        if is_in_air:
            was_in_air = is_in_air
        if was_in_air and not is_in_air:
            for task in running_tasks:
                task.cancel()
                try:
                    await task
                except asyncio.CancelledError:
                    pass
            await asyncio.get_event_loop().shutdown_asyncgens()
            return


async def run():
    drone = await connect()
    running_tasks = [asyncio.ensure_future(print_mission_progress(drone))]
    termination_task = asyncio.ensure_future(observe_is_in_air(drone, running_tasks))
    items = [MissionItem(lat, lon, 25, 10, True, NAN, NAN, MissionItem.CameraAction.NONE, NAN, NAN, NAN, NAN, NAN,
                         MissionItem.VehicleAction.NONE) for lat, lon in WAYPOINTS]
    await drone.mission.set_return_to_launch_after_mission(True)
    print("-- Uploading mission")
    await drone.mission.upload_mission(MissionPlan(items))
    await wait_for_position(drone)
    print("-- Arming")
    await drone.action.arm()
    print("-- Starting mission")
    await drone.mission.start_mission()
    await termination_task


asyncio.run(run())
