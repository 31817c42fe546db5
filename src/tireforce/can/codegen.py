"""The code objects of the generated decoders and encoders, compiled once per process.

The codecs are generated Python source (one function per message, its layout's constants
inlined) that ``compile`` turns into a code object in a few milliseconds per message: tens
of milliseconds per pipeline, paid again by every log of a batch or of a multi-log replay.
A code object is immutable, so the same one is executed into each new namespace.
"""

from __future__ import annotations

import functools
from types import CodeType

__all__ = ["compiled"]


@functools.lru_cache(maxsize=512)
def compiled(source: str, filename: str, mode: str) -> CodeType:
    """``compile(source, filename, mode)``, once per process for the same arguments."""
    return compile(source, filename, mode)
