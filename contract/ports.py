"""UDP endpoints and MAVLink identities of stack ``--instance N`` (the PX4 SITL way).

Port plan, N = 0..MAX_INSTANCE (checked for collisions by tests/test_ports.py):

=====================  ==================  ==============================================
what                   port                who binds / who sends
=====================  ==================  ==============================================
HIL                    4560 + N            the autopilot binds; its SITL sends HIL_SENSOR
GCS (autopilot side)   18570 + N           the autopilot binds; answers whoever writes
QGroundControl         14550, every N      QGC binds; every autopilot streams to it, so
                                           one QGC sees every vehicle (by system id)
API (MAVSDK, zagi-gcs) 14540 + N           the client binds; N >= 10 skip 14550: 14541 + N
world (faults, truth)  14700 + N           the SITL binds
=====================  ==================  ==============================================

System ids: the vehicle of instance N is system 1 + N (its autopilot component 1, its SITL
component 200), as PX4 SITL numbers them; ground stations are 255/190.
"""

HOST = "127.0.0.1"

HIL_PORT = 4560          #: autopilot binds; the SITL sends HIL_SENSOR to it
WORLD_PORT = 14700       #: SITL binds; fault commands in, ground truth out
GCS_QGC_PORT = 14550     #: autopilot streams to QGroundControl here (one port for every instance)
GCS_API_PORT = 14540     #: autopilot streams to API clients / zagi-gcs here
AUTOPILOT_GCS_PORT = 18570  #: autopilot binds; answers whoever writes (MAVProxy ``udpout``, PX4 SITL's port)

MAX_INSTANCE = 99

AUTOPILOT_SYSID, AUTOPILOT_COMPID = 1, 1     # instance 0's; MAV_COMP_ID_AUTOPILOT1
SITL_SYSID, SITL_COMPID = 1, 200
GCS_SYSID, GCS_COMPID = 255, 190

#: How long (wall-clock s) a peer of the world endpoint stays subscribed after it last wrote.
WORLD_PEER_TIMEOUT_S = 5.0
#: At most this many peers of the world endpoint; one gets the truth once it has written twice.
WORLD_MAX_PEERS = 16


def check_instance(instance: int) -> int:
    """``instance`` as an int, if it is a whole number 0..MAX_INSTANCE."""
    try:
        ok = not isinstance(instance, bool) and int(instance) == instance and 0 <= instance <= MAX_INSTANCE
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise ValueError(f"instance must be 0..{MAX_INSTANCE}, got {instance!r}")
    return int(instance)


def port(base: int, instance: int = 0) -> int:
    """The port ``base`` (one of the ``*_PORT`` constants) of stack ``instance``."""
    n = check_instance(instance)
    if base == GCS_QGC_PORT:
        return GCS_QGC_PORT
    if base == GCS_API_PORT:
        return GCS_API_PORT + n + (1 if n >= GCS_QGC_PORT - GCS_API_PORT else 0)
    return base + n


def vehicle_sysid(instance: int = 0) -> int:
    """The MAVLink system id of the vehicle of stack ``instance``: 1 + N."""
    return AUTOPILOT_SYSID + check_instance(instance)
