"""Flight logs: every MAVLink frame in and out as a ``.tlog`` (:mod:`companion.logs.tlog`)
and a per-frame columnar log in crash-safe blocks (:mod:`companion.logs.framelog`).
Both write from a thread, never from the event loop, and lose at most ~100 ms to a SIGKILL."""
