"""The serial protocol between the host computer and the microcontroller.

`_frame` is the line format, `link` the host side on pyserial, `emulator` an emulated
microcontroller for tests (watchdog, fault injection) on a pseudo-terminal pair.
"""

from ._frame import ERROR_CODES as ERROR_CODES
from ._frame import KINDS as KINDS
from ._frame import MAX_LINE as MAX_LINE
from ._frame import FrameError as FrameError
from ._frame import LineBuffer as LineBuffer
from ._frame import Message as Message
from ._frame import checksum as checksum
from ._frame import decode as decode
from ._frame import encode as encode
from ._frame import seq_newer as seq_newer
from .emulator import HEARTBEAT_PERIOD_S as HEARTBEAT_PERIOD_S
from .emulator import ODOMETRY_PERIOD_S as ODOMETRY_PERIOD_S
from .emulator import PLATFORM_STEP as PLATFORM_STEP
from .emulator import WATCHDOG_S as WATCHDOG_S
from .emulator import EmulatedDevice as EmulatedDevice
from .emulator import Faults as Faults
from .link import Acked as Acked
from .link import Booted as Booted
from .link import LineRejected as LineRejected
from .link import LinkEvent as LinkEvent
from .link import LinkStats as LinkStats
from .link import Nakked as Nakked
from .link import OdometryReport as OdometryReport
from .link import SafeEntered as SafeEntered
from .link import SeqRejected as SeqRejected
from .link import SerialLink as SerialLink
from .link import StateReport as StateReport
from .link import Unacknowledged as Unacknowledged
from .link import WriteFailed as WriteFailed
