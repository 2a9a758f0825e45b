"""The parameter protocol (mavlink.io "Parameter Protocol").

PARAM_REQUEST_LIST -> every PARAM_VALUE (index order of autopilot/parameters.toml);
PARAM_REQUEST_READ by id or index -> PARAM_VALUE; PARAM_SET -> PARAM_VALUE with the new value.
A refused set (unknown id, out of range, not an allowed value) changes nothing: a STATUSTEXT says
why and, for a known id, PARAM_VALUE repeats the current value. Integer parameters are INT32 and
travel bytewise (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE, what PX4, QGroundControl and MAVSDK
use); a PARAM_SET of an integer parameter sent as REAL32 is read as the number it says.
"""

from __future__ import annotations

from contract.dialect import param_from_wire, param_to_wire, zagi
from contract.severity import SEV_WARNING

from ..params import ParamError

REAL32, INT32 = zagi.MAV_PARAM_TYPE_REAL32, zagi.MAV_PARAM_TYPE_INT32


def _pid(raw) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return raw.split("\x00", 1)[0].strip()


class ParamService:
    def __init__(self, link, params, on_change=None):
        self.link = link
        self.params = params
        self.on_change = on_change

    def value_msg(self, name: str):
        s = self.params.specs[name]
        ptype = INT32 if s.is_int else REAL32
        return self.link.mav.param_value_encode(name.encode(), param_to_wire(self.params[name], ptype), ptype,
                                                len(self.params.names), self.params.index(name))

    def handle(self, m, addr) -> bool:
        kind = m.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for name in self.params.names:
                self.link.send(self.value_msg(name), addr)
            return True
        if kind == "PARAM_REQUEST_READ":
            name = _pid(m.param_id)
            if m.param_index >= 0:
                if m.param_index >= len(self.params.names):
                    self.link.statustext(SEV_WARNING, f"param read: no parameter at index {m.param_index}", addr)
                    return True
                name = self.params.names[m.param_index]
            if name not in self.params.specs:
                self.link.statustext(SEV_WARNING, f"param read: unknown parameter {name!r}", addr)
                return True
            self.link.send(self.value_msg(name), addr)
            return True
        if kind == "PARAM_SET":
            name = _pid(m.param_id)
            try:
                self.params.set(name, param_from_wire(m.param_value, m.param_type))
            except ParamError as exc:
                self.link.statustext(SEV_WARNING, f"param set refused: {exc}", addr)
                if name in self.params.specs:
                    self.link.send(self.value_msg(name), addr)
                return True
            for same in self.params.names_of(name):        # echo to every GCS, under every id of the value
                self.link.send(self.value_msg(same))
            if self.on_change:
                self.on_change(name)
            return True
        return False
