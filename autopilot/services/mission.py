"""The mission protocol for the mission types MISSION, FENCE and RALLY (mavlink.io "Mission Protocol").

Upload: MISSION_COUNT -> MISSION_REQUEST_INT(seq) ... MISSION_ITEM_INT -> MISSION_ACK. The new
mission replaces the old only when every item arrived and passed the checks
(:func:`contract.mission.check_mission`); a bad item ends the upload with the MISSION_ACK error
for it and the old mission stays. Out-of-order or duplicate items are answered by requesting the
expected one again; a request unanswered for 1500 ms (wall clock) is repeated up to 5 times, then
the upload is cancelled. Download: MISSION_REQUEST_LIST -> MISSION_COUNT, MISSION_REQUEST_INT(seq)
-> MISSION_ITEM_INT (MISSION_REQUEST -> MISSION_ITEM for old ground stations). The last item arriving
again just after an upload completed is answered with its MISSION_ACK again (the ACK was lost). MISSION_CLEAR_ALL
and count 0 clear; MISSION_SET_CURRENT sets the current item. Fence plans (polygons and circles,
inclusion and exclusion, a return point) and rally plans go the same way, checked by
:func:`contract.mission.check_plan`, one upload of any type at a time.
"""

from __future__ import annotations

import math
import time

from contract import mission as mi
from contract.dialect import zagi
from contract.severity import SEV_INFO, SEV_WARNING

TIMEOUT_S = 1.5
RETRIES = 5
#: after an upload completes, its last item arriving again within this long (wall s) is answered
#: with the MISSION_ACK again: the ACK was lost and the client re-sends (mavlink.io)
DONE_ACK_S = TIMEOUT_S * RETRIES
MISSION = zagi.MAV_MISSION_TYPE_MISSION
TYPES = (mi.TYPE_MISSION, mi.TYPE_FENCE, mi.TYPE_RALLY)


class MissionService:
    def __init__(self, link, core, log=print):
        self.link = link
        self.core = core
        self.log = log
        self.plans: dict[int, list[mi.MissionItem]] = {t: [] for t in TYPES}
        self._up = None          # upload in progress: dict(addr, count, items, expected, sent_at, retries)
        self._done = None        # the last completed upload: (addr, count, wall time) -- see handle()

    @property
    def items(self) -> list[mi.MissionItem]:
        """The mission (type MISSION)."""
        return self.plans[MISSION]

    @items.setter
    def items(self, items) -> None:
        self.plans[MISSION] = list(items)

    # -- helpers -------------------------------------------------------------------------------
    def _ack(self, addr, m, code):
        self.link.send(self.link.mav.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(), code,
                                                        getattr(m, "mission_type", MISSION)), addr)

    def _request(self, now):
        up = self._up
        up["sent_at"] = now
        self.link.send(self.link.mav.mission_request_int_encode(up["sys"], up["comp"], up["expected"], up["type"]),
                       up["addr"])

    def _fail_upload(self, code, why):
        up = self._up
        self._up = None
        self.link.send(self.link.mav.mission_ack_encode(up["sys"], up["comp"], code, up["type"]), up["addr"])
        self.link.statustext(SEV_WARNING, f"{mi.TYPE_NAMES[up['type']]} upload refused: {why}")

    # -- messages ------------------------------------------------------------------------------
    def handle(self, m, addr) -> bool:
        """Handle a mission message; returns False if it was not one."""
        kind = m.get_type()
        now = time.monotonic()
        mtype = getattr(m, "mission_type", MISSION)
        if mtype not in TYPES and not (kind == "MISSION_CLEAR_ALL" and mtype == mi.TYPE_ALL):
            if kind in ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
                        "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL"):
                self._ack(addr, m, mi.UNSUPPORTED)
                return True
            return kind in ("MISSION_ACK", "MISSION_SET_CURRENT")
        name = mi.TYPE_NAMES.get(mtype, "every plan")
        if kind == "MISSION_COUNT":
            # the upload belongs to the client that started it, while that client keeps answering: one
            # silent for a protocol timeout (1.5 s) loses it to the next MISSION_COUNT
            if self._up is not None and self._up["addr"] != addr and now - self._up["heard_at"] < TIMEOUT_S:
                self._ack(addr, m, mi.DENIED)
                self.link.statustext(SEV_WARNING, f"{name} upload refused: another upload is in progress")
                return True
            if m.count > mi.MAX_ITEMS:
                self._ack(addr, m, mi.NO_SPACE)
                self.link.statustext(SEV_WARNING, f"{name} upload refused: {m.count} items, at most {mi.MAX_ITEMS}")
                return True
            if m.count == 0:
                self._up = None
                self._set(mtype, [])
                self._ack(addr, m, mi.ACCEPTED)
                return True
            self._up = {"addr": addr, "sys": m.get_srcSystem(), "comp": m.get_srcComponent(), "type": mtype,
                        "count": m.count, "items": [], "expected": 0, "sent_at": now, "retries": 0,
                        "heard_at": now}
            self._request(now)
            return True
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            up = self._up
            if up is None or up["addr"] != addr or up["type"] != mtype:
                done = self._done
                if (done is not None and done[0] == addr and m.seq == done[1] - 1
                        and now - done[2] < DONE_ACK_S and done[3] == mtype):
                    # the last item again: our MISSION_ACK was lost and the client re-sends; ack again
                    self.link.send(self.link.mav.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(),
                                                                    mi.ACCEPTED, mtype), addr)
                    return True
                self._ack(addr, m, mi.ERROR)          # an item outside any upload
                return True
            up["heard_at"] = now
            if m.seq != up["expected"]:
                self._request(now)                    # duplicate or out of order: ask again
                return True
            item = item_from_message(m)
            code, why = mi.check_plan_item(mtype, item, up["count"])
            if code != mi.ACCEPTED:
                self._fail_upload(code, why)
                return True
            up["items"].append(item)
            up["retries"] = 0
            if len(up["items"]) == up["count"]:
                code, why = mi.check_plan(mtype, up["items"])
                if code != mi.ACCEPTED:
                    self._fail_upload(code, why)
                    return True
                items = up["items"]
                self._up = None
                self._done = (addr, len(items), now, mtype)
                self._set(mtype, items)
                self.link.send(self.link.mav.mission_ack_encode(m.get_srcSystem(), m.get_srcComponent(),
                                                                mi.ACCEPTED, mtype), addr)
                self.link.statustext(SEV_INFO, f"{name} of {len(items)} items accepted")
            else:
                up["expected"] += 1
                self._request(now)
            return True
        if kind == "MISSION_REQUEST_LIST":
            self.link.send(self.link.mav.mission_count_encode(m.get_srcSystem(), m.get_srcComponent(),
                                                              len(self.plans[mtype]), mtype), addr)
            return True
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            plan = self.plans[mtype]
            if not 0 <= m.seq < len(plan):
                self._ack(addr, m, mi.INVALID_SEQUENCE)
                return True
            it = plan[m.seq]
            cur = 1 if mtype == MISSION and m.seq == self.core.executor.current else 0
            if kind == "MISSION_REQUEST_INT":
                out = self.link.mav.mission_item_int_encode(
                    m.get_srcSystem(), m.get_srcComponent(), it.seq, it.frame, it.command, cur,
                    it.autocontinue, it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, mtype)
            else:
                frame = {5: 0, 6: 3}.get(it.frame, it.frame)
                out = self.link.mav.mission_item_encode(
                    m.get_srcSystem(), m.get_srcComponent(), it.seq, frame, it.command, cur,
                    it.autocontinue, it.param1, it.param2, it.param3, it.param4, it.x * 1e-7, it.y * 1e-7,
                    it.z, mtype)
            self.link.send(out, addr)
            return True
        if kind == "MISSION_ACK":
            return True                               # end of a download
        if kind == "MISSION_CLEAR_ALL":
            if mtype == mi.TYPE_ALL:
                for t in TYPES:
                    self._set(t, [])
            else:
                self._set(mtype, [])
            self._up = None
            self._ack(addr, m, mi.ACCEPTED)
            return True
        if kind == "MISSION_SET_CURRENT":
            ok, why = self.core.set_current(m.seq)
            if not ok:
                self.link.statustext(SEV_WARNING, f"set current refused: {why}")
            self.link.send_mission_current()
            return True
        return False

    def _set(self, mtype: int, items):
        self.plans[mtype] = list(items)
        if mtype == mi.TYPE_FENCE:
            self.core.set_fence(self.plans[mtype])
        elif mtype == mi.TYPE_RALLY:
            self.core.set_rally(self.plans[mtype])
        else:
            self.core.set_mission(self.plans[mtype])
            self.link.send_mission_current()

    def tick(self, now: float) -> None:
        """Wall-clock timeouts of an upload in progress."""
        up = self._up
        if up is None or now - up["sent_at"] < TIMEOUT_S:
            return
        if up["retries"] >= RETRIES:
            self._fail_upload(mi.OPERATION_CANCELLED, f"no item {up['expected']} after {RETRIES} requests")
            return
        up["retries"] += 1
        self._request(now)


def item_from_message(m) -> mi.MissionItem:
    """The mission item a MISSION_ITEM_INT (or the deprecated MISSION_ITEM, float degrees in a
    non-INT frame) carries."""
    if m.get_type() == "MISSION_ITEM":
        x, y = _to_int_coord(m.x), _to_int_coord(m.y)
        placed = m.command in mi.NAV_COMMANDS or m.command in mi.POSITION_COMMANDS
        frame = {0: 5, 3: 6}.get(m.frame, m.frame) if placed else m.frame
    else:
        x, y, frame = m.x, m.y, m.frame
    return mi.MissionItem(m.seq, frame, m.command, m.param1, m.param2, m.param3, m.param4,
                          x, y, float(m.z), m.current, m.autocontinue)


def _to_int_coord(v: float) -> int:
    if not math.isfinite(v):
        return 2_000_000_000          # out of range: refused by check_item
    return int(round(v * 1e7))
