"""Mirrors MAVSDK-Python's examples/manual_control.py: centred input, arm, takeoff, 5 s, centred input, start
position control, then random inputs from the example's list at 10 Hz for ever (the test ends it). Its
random.randint is unseeded, as in the example."""

import asyncio
import random

from _connect import connect, wait_for_position

manual_inputs = [
    [0, 0, 0.5, 0], [-1, 0, 0.5, 0], [1, 0, 0.5, 0], [0, -1, 0.5, 0], [0, 1, 0.5, 0],
    [0, 0, 0.5, -1], [0, 0, 0.5, 1], [0, 0, 1, 0], [0, 0, 0, 0],
]  # [roll, pitch, throttle, yaw]


async def manual_controls():
    drone = await connect()
    await wait_for_position(drone)
    await drone.manual_control.set_manual_control_input(float(0), float(0), float(0.5), float(0))
    print("-- Arming")
    await drone.action.arm()
    print("-- Taking off")
    await drone.action.takeoff()
    await asyncio.sleep(5)
    await drone.manual_control.set_manual_control_input(float(0), float(0), float(0.5), float(0))
    print("-- Starting manual control")
    await drone.manual_control.start_position_control()
    while True:
        roll, pitch, throttle, yaw = (float(v) for v in manual_inputs[random.randint(0, len(manual_inputs) - 1)])
        await drone.manual_control.set_manual_control_input(pitch, roll, throttle, yaw)
        await asyncio.sleep(0.1)


asyncio.run(manual_controls())
