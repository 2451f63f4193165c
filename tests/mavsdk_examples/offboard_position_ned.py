"""Mirrors MAVSDK-Python's examples/offboard_position_ned.py: arm, setpoint (0, 0, 0, 0), start, four
position setpoints (10, 10, 15, 10 s), stop."""

import asyncio

from mavsdk.offboard import OffboardError, PositionNedYaw

from _connect import connect, wait_for_position

LEGS = [((0.0, 0.0, -5.0, 0.0), 10), ((5.0, 0.0, -5.0, 90.0), 10), ((5.0, 10.0, -5.0, 90.0), 15),
        ((0.0, 10.0, 0.0, 180.0), 10)]


async def run():
    drone = await connect()
    await wait_for_position(drone)
    print("-- Arming")
    await drone.action.arm()
    print("-- Setting initial setpoint")
    await drone.offboard.set_position_ned(PositionNedYaw(0.0, 0.0, 0.0, 0.0))
    print("-- Starting offboard")
    try:
        await drone.offboard.start()
    except OffboardError as error:
        print(f"Starting offboard mode failed with error code: {error._result.result}")
        print("-- Disarming")
        await drone.action.disarm()
        raise SystemExit(1)  # (the example returns; the test wants to know)
    for setpoint, seconds in LEGS:
        print(f"-- Go {setpoint}")
        await drone.offboard.set_position_ned(PositionNedYaw(*setpoint))
        await asyncio.sleep(seconds)
    print("-- Stopping offboard")
    try:
        await drone.offboard.stop()
    except OffboardError as error:
        print(f"Stopping offboard mode failed with error code: {error._result.result}")
        raise SystemExit(1)
    print("-- Offboard stopped")


asyncio.run(run())
