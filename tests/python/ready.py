"""Start a process and wait until it says it is ready, instead of sleeping a fixed time: on a
loaded machine the driver's imports and model load can take longer than any fixed sleep, and a
robot stand-in started before the driver listens runs its session into a closed port."""
from __future__ import annotations

import os
import select
import subprocess
import time


def start_until(args, marker: str, timeout: float = 60.0, **popen_kw):
    """Popen(args, stdout=PIPE, ...) and read its stdout until ``marker`` appears; returns the
    process and the text read so far (prepend it to what ``communicate()`` returns later).
    The bytes are read from the file descriptor, never through the text wrapper, so nothing is
    left in a buffer that ``communicate()`` would not see.  Raises AssertionError, with the
    output, when the process exits or the timeout passes first."""
    p = subprocess.Popen(args, stdout=subprocess.PIPE, **popen_kw)
    fd, buf, end = p.stdout.fileno(), b"", time.monotonic() + timeout
    while marker.encode() not in buf:
        left = end - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            p.kill()
            p.wait()
            raise AssertionError(f"{args[3:5]}: no {marker!r} within {timeout:g} s:\n{buf.decode(errors='replace')}")
        chunk = os.read(fd, 65536)
        if not chunk:
            p.wait()
            raise AssertionError(f"{args[3:5]} exited ({p.returncode}) before {marker!r}:\n"
                                 f"{buf.decode(errors='replace')}")
        buf += chunk
    return p, buf.decode(errors="replace")
