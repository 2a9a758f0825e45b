"""MAVLink 2 signing on the GCS link: SETUP_SIGNING, and a refusal for every unsigned write.

With a key (``zagi-autopilot --signing-key FILE``, or a SETUP_SIGNING received) the GCS link signs
what it sends and handles, of what it receives, only validly signed messages and unsigned reads
(:func:`contract.signing.is_read`). Every other unsigned message is answered, so its sender learns
why nothing happened: a command with COMMAND_ACK DENIED, a mission write with MISSION_ACK DENIED,
anything else with a STATUSTEXT (at most one a second).

SETUP_SIGNING (mavlink.io: "should only be accepted over a secure link") is taken only when the
autopilot was started with ``--signing-key FILE`` (the operator chose to manage signing; without it
a stranger's SETUP_SIGNING would lock every ground station out -- the fuzzer found that). Then,
while signing is off, from any ground station on this machine (every link here is loopback, the
secure link of a SITL), and while it is on only when it is itself validly signed (key rotation, or
an all-zero key that turns signing off). The new key is written to FILE, so a restart keeps it.
"""

from __future__ import annotations

import time

from contract.dialect import zagi
from contract.severity import SEV_NOTICE, SEV_WARNING
from contract.signing import is_disable, save_key

_MISSION_WRITES = frozenset(("MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_CLEAR_ALL",
                             "MISSION_SET_CURRENT", "MISSION_WRITE_PARTIAL_LIST"))
#: at most one "unsigned" STATUSTEXT per this many wall seconds
REPORT_S = 1.0


class SigningService:
    def __init__(self, link, key: bytes | None = None, key_file=None, log=print, param_value=None):
        self.link = link
        self.param_value = param_value      # name -> PARAM_VALUE: a refused PARAM_SET is answered with it
        self.key_file = key_file
        self.log = log
        self._next_report = 0.0
        link.set_signing(key)

    @property
    def on(self) -> bool:
        return self.link.key is not None

    def handle(self, m, addr) -> bool:
        if m.get_type() != "SETUP_SIGNING":
            return False
        if m.target_system not in (0, self.link.mav.srcSystem):
            return True
        if self.on and not m.get_signed():
            self.refuse(m, addr)
            return True
        if self.key_file is None:
            self.link.statustext(SEV_WARNING, "SETUP_SIGNING refused: start zagi-autopilot with --signing-key FILE "
                                              "to allow signing to be set up", addr)
            return True
        key = None if is_disable(m) else bytes(m.secret_key)
        try:                             # saved first: a key that a restart would lose is not taken
            if key is None:
                self.key_file.unlink(missing_ok=True)
            else:
                save_key(self.key_file, key)
        except OSError as exc:
            self.link.statustext(SEV_WARNING, f"SETUP_SIGNING refused: cannot write {self.key_file}: {exc.strerror}",
                                 addr)
            return True
        self.link.set_signing(key)
        if key is not None and m.initial_timestamp:
            for mav in (self.link.mav, self.link.rx):
                mav.signing.timestamp = max(mav.signing.timestamp, int(m.initial_timestamp))
        text = f"signing {'on' if key is not None else 'off'} (SETUP_SIGNING); key saved to {self.key_file}"
        self.log(f"zagi-autopilot: {text}")
        self.link.statustext(SEV_NOTICE, text[:200], addr)
        return True

    def refuse_waiting(self) -> None:
        """Answer every unsigned write the link held back."""
        for m, addr in self.link.take_refused():
            self.refuse(m, addr)

    def refuse(self, m, addr) -> None:
        kind = m.get_type()
        tgt = getattr(m, "target_system", 0)
        if tgt not in (0, self.link.mav.srcSystem):
            return
        mav = self.link.mav
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self.link.send(mav.command_ack_encode(m.command, zagi.MAV_RESULT_DENIED, 0, 0, m.get_srcSystem(),
                                                  m.get_srcComponent()), addr)
        elif kind in _MISSION_WRITES:
            self.link.send(mav.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(), zagi.MAV_MISSION_DENIED,
                                                  getattr(m, "mission_type", 0)), addr)
        now = time.monotonic()
        if now >= self._next_report or kind == "PARAM_SET":
            self._next_report = now + REPORT_S
            self.link.statustext(SEV_WARNING, f"{kind} refused: signing is on and it was not validly signed", addr)
        if kind == "PARAM_SET" and self.param_value is not None:
            name = m.param_id.split("\0", 1)[0] if isinstance(m.param_id, str) else ""
            try:
                self.link.send(self.param_value(name), addr)      # the value stays what it was (PX4)
            except KeyError:
                pass
