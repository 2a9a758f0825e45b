"""A minimal HIL peer for testing the SITL without the autopilot: ``python -m sitl.echo``.

Binds the autopilot's HIL port, answers every HIL_SENSOR with a HIL_ACTUATOR_CONTROLS that
carries its ``time_usec`` and holds fixed channel values (armed, by default the trim of the
``book`` airframe at 10 m/s), so the world flies open-loop. Used by the tests and by
``scripts/bench_sitl.py``; it is a tool, not an autopilot.
"""

from __future__ import annotations

import argparse
import sys

from contract.dialect import zagi
from contract.endpoint import MavEndpoint
from contract.hil import HIL_ACTUATOR_LOCKSTEP_FLAG
from contract.modes import MAV_MODE_FLAG_SAFETY_ARMED
from contract.ports import AUTOPILOT_COMPID, HIL_PORT, HOST, port, vehicle_sysid


def trim_channels(airframe: str = "book", airspeed: float = 10.0) -> list[float]:
    from zagi_airframe.airframe import load_airframe
    from zagi_airframe.trim import trim
    af = load_airframe(airframe)
    tr = trim(airspeed, airframe=af)
    e, a = tr.elevator / af.max_deflection, tr.aileron / af.max_deflection
    return [e + a, e - a, tr.rudder / af.max_deflection, tr.throttle]


def run(instance: int = 0, channels=None, armed: bool = True, count: int | None = None,
        host: str = HOST) -> int:
    """Echo until ``count`` HIL_SENSOR messages were answered (forever if None)."""
    channels = list(channels if channels is not None else trim_channels())
    controls = channels + [0.0] * (16 - len(channels))
    mode = MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
    link = MavEndpoint(vehicle_sysid(instance), AUTOPILOT_COMPID, bind=(host, port(HIL_PORT, instance)))
    tx = link.mav
    answered = 0
    sensor_id = zagi.MAVLINK_MSG_ID_HIL_SENSOR
    try:
        while count is None or answered < count:
            for m, addr in link.receive():         # busy-poll, as a lockstep peer should
                if m.get_msgId() == sensor_id:
                    link.send(tx.hil_actuator_controls_encode(m.time_usec, controls, mode,
                                                              HIL_ACTUATOR_LOCKSTEP_FLAG), addr)
                    answered += 1
    finally:
        link.close()
    return answered


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sitl.echo", description=__doc__.splitlines()[0])
    ap.add_argument("--instance", type=int, default=0, help="instance N: its ports and system id 1+N (contract/ports.py), default 0")
    ap.add_argument("--channels", type=lambda s: [float(v) for v in s.split(",")],
                    help="left,right,rudder,throttle (default: book trim at 10 m/s)")
    ap.add_argument("--disarmed", action="store_true", help="send without SAFETY_ARMED")
    ap.add_argument("--count", type=int, help="stop after answering this many HIL_SENSOR")
    args = ap.parse_args(argv)
    try:
        run(args.instance, args.channels, not args.disarmed, args.count)
    except KeyboardInterrupt:
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
