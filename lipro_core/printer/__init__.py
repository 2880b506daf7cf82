"""The printer connection shared by FFF and DLP: Marlin's serial protocol and safety limits.

``open_port(url, settings)`` opens a connection, ``LineSender`` speaks the protocol,
``PrinterSink`` streams a job, ``emergency_stop(url)`` sends M112, ``Limits`` guards every
line, and ``gcode.parse`` reads G-code lines.
"""

from lipro_core.printer.gcode import checksum, frame, parse, strip_comment
from lipro_core.printer.guard import Limits
from lipro_core.printer.port import emergency_stop, open_port
from lipro_core.printer.sender import LineSender, SenderStats
from lipro_core.printer.sink import PrinterSink

__all__ = [
    "LineSender",
    "Limits",
    "PrinterSink",
    "SenderStats",
    "checksum",
    "emergency_stop",
    "frame",
    "open_port",
    "parse",
    "strip_comment",
]
