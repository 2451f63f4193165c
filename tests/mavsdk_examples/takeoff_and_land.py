"""Mirrors MAVSDK-Python's examples/takeoff_and_land.py: arm, takeoff, 10 s, land (status texts printed)."""

import asyncio

from _connect import connect, wait_for_position


async def print_status_text(drone):
    try:
        async for status_text in drone.telemetry.status_text():
            print(f"Status: {status_text.type}: {status_text.text}")
    except asyncio.CancelledError:
        return


async def run():
    drone = await connect()
    status_text_task = asyncio.ensure_future(print_status_text(drone))
    await wait_for_position(drone)
    print("-- Arming")
    await drone.action.arm()
    print("-- Taking off")
    await drone.action.takeoff()
    await asyncio.sleep(10)
    print("-- Landing")
    await drone.action.land()
    status_text_task.cancel()


asyncio.run(run())
