"""MAVLink microservices of the autopilot, one module each (as MAVSDK's plugins):

- :mod:`.command`   -- COMMAND_LONG / COMMAND_INT, COMMAND_ACK for every one
- :mod:`.mission`   -- the mission protocol (upload, download, clear, set current)
- :mod:`.params`    -- the parameter protocol (list, read, set)
- :mod:`.telemetry` -- HEARTBEAT, streamed telemetry, SET_MESSAGE_INTERVAL, REQUEST_MESSAGE

They talk through a :class:`GcsLink`-like object with ``send(msg, addr=None)`` (None: every
peer) and act on the :class:`autopilot.core.FlightCore`.
"""
