"""Mirrors MAVSDK-Python's examples/do_orbit.py: position AMSL, arm, takeoff, 10 s, do_orbit (10 m radius,
2 m/s, front to centre, 10 m above the start), 60 s, return to launch."""

import asyncio

from mavsdk.action import OrbitYawBehavior

from _connect import connect, wait_for_position


async def run():
    drone = await connect()
    await wait_for_position(drone)
    position = await drone.telemetry.position().__aiter__().__anext__()
    orbit_height = position.absolute_altitude_m + 10
    yaw_behavior = OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER
    print("-- Arming")
    await drone.action.arm()
    print("--- Taking Off")
    await drone.action.takeoff()
    await asyncio.sleep(10)
    print("Do orbit at 10m height from the ground")
    await drone.action.do_orbit(radius_m=10, velocity_ms=2, yaw_behavior=yaw_behavior,
                                latitude_deg=47.398036222362471, longitude_deg=8.5450146439425509,
                                absolute_altitude_m=orbit_height)
    await asyncio.sleep(60)
    await drone.action.return_to_launch()
    print("--- Landing")


asyncio.run(run())
