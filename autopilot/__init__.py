"""zagi-autopilot: estimation, guidance, control and mode logic for the Zagi, behind MAVLink.

The flight code (:mod:`autopilot.core` and the packages :mod:`~autopilot.navigation`,
:mod:`~autopilot.guidance`, :mod:`~autopilot.control`) is plain Python on floats with no
sockets, threads or clocks; :mod:`autopilot.server` and :mod:`autopilot.services` are the
MAVLink shell around it.
"""
