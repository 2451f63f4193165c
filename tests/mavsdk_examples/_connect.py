"""What every script here starts with, as every MAVSDK-Python example does: connect, wait for the vehicle (and,
where the example does, for a global position and home). The address is the examples' own unless the test
passes another in MAVSDK_EXAMPLE_ADDRESS."""

import os

from mavsdk import System

ADDRESS = os.environ.get("MAVSDK_EXAMPLE_ADDRESS", "udpin://0.0.0.0:14540")


async def connect() -> System:
    drone = System()
    await drone.connect(system_address=ADDRESS)
    print("Waiting for drone to connect...")
    async for state in drone.core.connection_state():
        if state.is_connected:
            print("-- Connected to drone!")
            break
    return drone


async def wait_for_position(drone: System) -> None:
    print("Waiting for drone to have a global position estimate...")
    async for health in drone.telemetry.health():
        if health.is_global_position_ok and health.is_home_position_ok:
            print("-- Global position estimate OK")
            break
