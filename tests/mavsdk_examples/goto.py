"""Mirrors MAVSDK-Python's examples/goto.py: home AMSL, arm, takeoff, 1 s, goto_location 20 m above home;
then stays connected for ever (the test ends it)."""

import asyncio

from _connect import connect, wait_for_position


async def run():
    drone = await connect()
    await wait_for_position(drone)
    print("Fetching amsl altitude at home location....")
    async for terrain_info in drone.telemetry.home():
        absolute_altitude = terrain_info.absolute_altitude_m
        break
    print("-- Arming")
    await drone.action.arm()
    print("-- Taking off")
    await drone.action.takeoff()
    await asyncio.sleep(1)
    flying_alt = absolute_altitude + 20.0
    await drone.action.goto_location(47.397606, 8.543060, flying_alt, 0)
    print("-- Going to location")
    while True:
        print("Staying connected, press Ctrl-C to exit")
        await asyncio.sleep(1)


asyncio.run(run())
