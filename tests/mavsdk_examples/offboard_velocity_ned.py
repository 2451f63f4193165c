"""Mirrors MAVSDK-Python's examples/offboard_velocity_ned.py: arm, setpoint (0, 0, 0, 0), start, seven
velocity setpoints with yaw (4 s each, the turn 2 s), stop."""

import asyncio

from mavsdk.offboard import OffboardError, VelocityNedYaw

from _connect import connect, wait_for_position

LEGS = [((0.0, 0.0, -2.0, 0.0), 4), ((2.0, 0.0, 0.0, 90.0), 4), ((-2.0, 0.0, 0.0, 270.0), 4),
        ((0.0, -2.0, 0.0, 90.0), 4), ((0.0, 2.0, 0.0, 90.0), 4), ((0.0, 0.0, 0.0, 180.0), 2),
        ((0.0, 0.0, 1.0, 0.0), 4)]


async def run():
    drone = await connect()
    await wait_for_position(drone)
    print("-- Arming")
    await drone.action.arm()
    print("-- Setting initial setpoint")
    await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    print("-- Starting offboard")
    try:
        await drone.offboard.start()
    except OffboardError as error:
        print(f"Starting offboard mode failed with error code: {error._result.result}")
        print("-- Disarming")
        await drone.action.disarm()
        raise SystemExit(1)
    for setpoint, seconds in LEGS:
        print(f"-- Velocity {setpoint}")
        await drone.offboard.set_velocity_ned(VelocityNedYaw(*setpoint))
        await asyncio.sleep(seconds)
    print("-- Stopping offboard")
    try:
        await drone.offboard.stop()
    except OffboardError as error:
        print(f"Stopping offboard mode failed with error code: {error._result.result}")
        raise SystemExit(1)
    print("-- Offboard stopped")


asyncio.run(run())
