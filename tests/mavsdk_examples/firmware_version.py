"""Mirrors MAVSDK-Python's examples/firmware_version.py: connect, info.get_version()."""

import asyncio

from _connect import connect


async def run():
    drone = await connect()
    info = await drone.info.get_version()
    print(info)


asyncio.run(run())
