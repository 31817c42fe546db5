"""CAN log readers for the replay of test-drive logs (candump ``-L``, ASC, BLF, gzip).

:func:`iter_log` picks the reader from the file's content and name; :func:`iter_candump`
is the fast candump text reader. Both yield :data:`LogFrame` tuples
``(timestamp_s, arbitration_id, flags, data, channel)``.
"""

from tireforce.logs.candump import iter_candump
from tireforce.logs.frames import (
    FLAG_BRS,
    FLAG_ERROR,
    FLAG_ESI,
    FLAG_EXTENDED,
    FLAG_FD,
    FLAG_REMOTE,
    BadLine,
    LogError,
    LogFrame,
)
from tireforce.logs.readers import iter_log

__all__ = [
    "FLAG_BRS",
    "FLAG_ERROR",
    "FLAG_ESI",
    "FLAG_EXTENDED",
    "FLAG_FD",
    "FLAG_REMOTE",
    "BadLine",
    "LogError",
    "LogFrame",
    "iter_candump",
    "iter_log",
]
