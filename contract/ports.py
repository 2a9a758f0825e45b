"""UDP endpoints and MAVLink identities (shared/DESIGN.md, "Ports and IDs")."""

HOST = "127.0.0.1"

HIL_PORT = 4560          #: autopilot binds; the SITL sends HIL_SENSOR to it
WORLD_PORT = 14600       #: SITL binds; fault commands in, ground truth out
GCS_QGC_PORT = 14550     #: autopilot streams to QGroundControl here
GCS_API_PORT = 14540     #: autopilot streams to API clients / zagi-gcs here
AUTOPILOT_GCS_PORT = 18570  #: autopilot binds; answers whoever writes (MAVProxy ``udpout``, PX4 SITL's port)

INSTANCE_STRIDE = 10     #: ``--instance N`` adds 10*N to every port

AUTOPILOT_SYSID, AUTOPILOT_COMPID = 1, 1     # MAV_COMP_ID_AUTOPILOT1
SITL_SYSID, SITL_COMPID = 1, 200
GCS_SYSID, GCS_COMPID = 255, 190

#: How long (wall-clock s) a peer of the world endpoint stays subscribed after it last wrote.
WORLD_PEER_TIMEOUT_S = 5.0
#: At most this many peers of the world endpoint; one gets the truth once it has written twice.
WORLD_MAX_PEERS = 16


def port(base: int, instance: int = 0) -> int:
    """Return ``base`` shifted for stack ``instance`` (``--instance N``: +10*N)."""
    if instance < 0:
        raise ValueError(f"instance must be >= 0, got {instance}")
    shifted = base + INSTANCE_STRIDE * int(instance)
    if shifted > 65535:
        raise ValueError(f"instance {instance} puts port {base} beyond 65535")
    return shifted
