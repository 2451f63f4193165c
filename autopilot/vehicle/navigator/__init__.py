"""The flight modes (PX4's navigator): one small object per mode, activated and run by the commander.

| mode | module | what it flies |
| --- | --- | --- |
| Hold | :mod:`.hold` | brake and hold, or a DO_REPOSITION target; idle on the ground |
| Takeoff | :mod:`.takeoff` | vertical climb to the takeoff altitude, then Hold |
| Mission | :mod:`.mission` | the mission executor's items |
| Return | :mod:`.rtl` | climb, fly home, land |
| Land | :mod:`.landing` | land here |
| Descend | :mod:`.descend` | open-loop descent (failsafe) |
| Offboard | :mod:`.offboard` | references from a source outside the navigator (scripted scenarios), or a ground station's setpoint stream |
| Position | :mod:`.position` | MANUAL_CONTROL sticks as velocity setpoints; centred: hold |
| Orbit | :mod:`.orbit` | a circle around a centre (DO_ORBIT) |
"""

from autopilot.vehicle.navigator.base import DISARM, Navigator, NavigatorMode, Transition
from autopilot.vehicle.navigator.descend import DescendMode
from autopilot.vehicle.navigator.hold import HoldMode
from autopilot.vehicle.navigator.landing import LandMode
from autopilot.vehicle.navigator.mission import MissionMode
from autopilot.vehicle.navigator.offboard import OffboardMode, ReferenceSource, SetpointStream, StreamedOffboardMode
from autopilot.vehicle.navigator.orbit import OrbitMode
from autopilot.vehicle.navigator.position import PositionMode
from autopilot.vehicle.navigator.rtl import ReturnMode
from autopilot.vehicle.navigator.takeoff import TakeoffMode

__all__ = ["Navigator", "NavigatorMode", "DISARM", "Transition", "HoldMode", "TakeoffMode", "MissionMode",
           "ReturnMode", "LandMode", "DescendMode", "OffboardMode", "ReferenceSource", "StreamedOffboardMode",
           "SetpointStream", "PositionMode", "OrbitMode"]
