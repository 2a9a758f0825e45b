"""``zagi-gcs``: the ground-station script -- missions, modes, parameters, faults, scenarios.

Talks MAVLink (pymavlink) to a running stack: the autopilot on its GCS link (by default it
listens on 127.0.0.1:14540 + 10 N, where the autopilot streams to API clients, like MAVSDK's
``udpin://:14540``), the SITL's world endpoint (127.0.0.1:14700 + N) for faults. ``run`` and
``campaign`` start stacks of their own.

Exit status: 0 done, 1 refused or unreachable (one line on stderr saying why), 2 bad input
(a file with line and column, an unknown name).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
from pathlib import Path

from contract.cmdline import parse_args
from contract.faults import MAGNITUDE_UNITS
from contract.modes import MODE_NAMES
from contract.ports import GCS_API_PORT, HOST, WORLD_PORT, port
from contract.signing import key_file_arg

from .client import LinkError
from .progress import reader_gone

EXAMPLES = """examples:
  zagi-gcs mission upload examples/square.plan
  zagi-gcs arm && zagi-gcs mode mission
  zagi-gcs param set EST_TYPE 3
  zagi-gcs fault inject attitude bias --axis pitch --magnitude 0.2
  zagi-gcs fault inject airspeed stuck --instance 1
  zagi-gcs watch
  zagi-gcs run scenarios/ch6_theta_bias.toml
  zagi-gcs campaign scenarios/ch6_theta_bias.toml --seeds 20 --jobs 2 --vary params.EST_TYPE=0,3
"""


class UsageError(ValueError):
    """Bad input: exit status 2."""


def parse_url(url: str) -> tuple[str, tuple[str, int]]:
    """``udpin:HOST:PORT`` (listen) or ``udpout:HOST:PORT`` (write first), as MAVProxy spells them."""
    parts = url.split(":")
    if len(parts) != 3 or parts[0] not in ("udpin", "udpout"):
        raise UsageError(f"{url!r}: give udpin:HOST:PORT or udpout:HOST:PORT")
    try:
        p = int(parts[2])
        if not 0 < p < 65536:
            raise ValueError
    except ValueError:
        raise UsageError(f"{url!r}: port {parts[2]!r} is not a UDP port") from None
    return parts[0], (parts[1] or HOST, p)


class Session:
    """The connections one command needs, opened on first use and closed at the end."""

    def __init__(self, args):
        self.args = args
        self._gcs = self._world = None

    def key(self) -> bytes | None:
        """The --signing-key's key (None without one)."""
        return self.args.signing_key.key if self.args.signing_key is not None else None

    def gcs(self):
        if self._gcs is None:
            from .client import GcsClient
            kind, addr = parse_url(self.args.gcs or f"udpin:{HOST}:{port(GCS_API_PORT, self.args.instance)}")
            try:
                self._gcs = (GcsClient(listen=addr, signing_key=self.key()) if kind == "udpin"
                             else GcsClient(connect=addr, signing_key=self.key()))
            except OSError as exc:
                raise LinkError(f"cannot open {addr[0]}:{addr[1]}: {exc.strerror} "
                                f"(another ground station on it? try --gcs udpout:...)") from None
            self._gcs.wait_heartbeat(self.args.timeout)
        return self._gcs

    def world(self):
        if self._world is None:
            from .world_client import WorldClient
            url = self.args.world or f"udpout:{HOST}:{port(WORLD_PORT, self.args.instance)}"
            kind, addr = parse_url(url)
            if kind != "udpout":
                raise UsageError(f"--world {url!r}: the world endpoint is written to: give udpout:HOST:PORT")
            self._world = WorldClient(addr=addr, signing_key=self.key())
            self._world.wait_heartbeat(self.args.timeout)
        return self._world

    def close(self):
        for c in (self._gcs, self._world):
            if c is not None:
                c.close()


def out(args, text: str, data=None) -> None:
    if args.json:
        print(json.dumps(data if data is not None else {"result": text}))
    else:
        print(text)


# -- mission --------------------------------------------------------------------------------------
def cmd_mission(args, s: Session) -> int:
    from contract import mission as mi
    from .missionfile import MissionFileError, read_mission, write_plan, write_wpl
    if args.action == "upload":
        try:
            items = read_mission(args.file)
        except MissionFileError as exc:
            raise UsageError(str(exc)) from None
        from .progress import ProgressBar
        bar = ProgressBar(len(items), "upload", "items", enabled=not args.json)
        s.gcs().upload_mission(items, lambda done, total: bar.update(done))
        bar.close()
        extra, layers = "", {}
        if Path(args.file).suffix == ".plan":          # as QGC's Upload: the plan's fence and rally points too
            from .missionfile import read_plan_fence_rally
            fence, rally = read_plan_fence_rally(args.file)
            for mtype, layer in ((mi.TYPE_FENCE, fence), (mi.TYPE_RALLY, rally)):
                if layer:
                    s.gcs().upload_mission(layer, mission_type=mtype)
                    layers[mi.TYPE_NAMES[mtype]] = len(layer)
            extra = "".join(f", {name} of {n} items" for name, n in layers.items())
        out(args, f"mission of {len(items)} items{extra} uploaded: MAV_MISSION_ACCEPTED",
            {"result": "MAV_MISSION_ACCEPTED", "items": len(items), **layers})
    elif args.action == "download":
        items = s.gcs().download_mission()
        if args.file:
            f = Path(args.file)
            # the file's home is the vehicle's (a WPL file's line 0, a plan's plannedHomePosition)
            home = None if items and mi.has_home_line(items) else s.gcs().home_position()
            (write_wpl if f.suffix in (".waypoints", ".txt") else write_plan)(items, f, home)
        if args.json:
            from dataclasses import asdict
            print(json.dumps({"items": [asdict(it) for it in items], "file": args.file}))
        else:
            for it in items:
                print(f"{it.seq:3d} cmd {it.command:3d} frame {it.frame} "
                      f"{it.x * 1e-7:.7f} {it.y * 1e-7:.7f} {it.z:.1f}  p {it.param1:g} {it.param2:g} "
                      f"{it.param3:g} {it.param4:g}")
            print(f"{len(items)} items" + (f" written to {args.file}" if args.file else ""))
    else:
        s.gcs().clear_mission()
        out(args, "mission cleared: MAV_MISSION_ACCEPTED")
    return 0


def cmd_plan_layer(args, s: Session) -> int:
    """``zagi-gcs fence|rally upload FILE.plan | download [FILE] | clear``: the geofence and the
    rally points (mission types FENCE and RALLY), read from and written to a QGC .plan."""
    from contract import mission as mi
    from .missionfile import MissionFileError, read_plan_fence_rally, write_plan
    mtype = mi.TYPE_FENCE if args.command == "fence" else mi.TYPE_RALLY
    what = mi.TYPE_NAMES[mtype]
    if args.action == "upload":
        try:
            fence, rally = read_plan_fence_rally(args.file)
        except MissionFileError as exc:
            raise UsageError(str(exc)) from None
        items = fence if mtype == mi.TYPE_FENCE else rally
        s.gcs().upload_mission(items, mission_type=mtype)
        out(args, f"{what} of {len(items)} items uploaded: MAV_MISSION_ACCEPTED",
            {"result": "MAV_MISSION_ACCEPTED", "items": len(items)})
    elif args.action == "download":
        items = s.gcs().download_mission(mission_type=mtype)
        if args.file:
            write_plan([], Path(args.file), fence=items if mtype == mi.TYPE_FENCE else (),
                       rally=items if mtype == mi.TYPE_RALLY else ())
        if args.json:
            from dataclasses import asdict
            print(json.dumps({"items": [asdict(it) for it in items], "file": args.file}))
        else:
            for it in items:
                print(f"{it.seq:3d} {mi.COMMAND_NAMES.get(it.command, it.command)} {it.lat:.7f} {it.lon:.7f} "
                      f"{it.z:.1f}  p1 {it.param1:g}")
            print(f"{len(items)} {what} items" + (f" written to {args.file}" if args.file else ""))
    else:
        s.gcs().clear_mission(mission_type=mtype)
        out(args, f"{what} cleared: MAV_MISSION_ACCEPTED")
    return 0


# -- vehicle commands -------------------------------------------------------------------------------


def cmd_arm(args, s):
    s.gcs().arm(args.command == "arm", force=args.force)
    out(args, f"{args.command}ed: MAV_RESULT_ACCEPTED")
    return 0


def cmd_signing(args, s):
    """SETUP_SIGNING: give the autopilot the --signing-key (setup), or turn signing off (off)."""
    from contract.signing import KEY_BYTES, timestamp_now
    key = s.key()
    if key is None:
        raise UsageError("signing: give the key with --signing-key FILE (64 hex digits or a passphrase)")
    g = s.gcs()
    n = len(g.statustexts)
    if args.action == "setup":
        msg = g.mav.setup_signing_encode(1, 1, list(key), timestamp_now())
    else:
        msg = g.mav.setup_signing_encode(1, 1, [0] * KEY_BYTES, 0)
    g.send(msg)
    try:
        g.wait(lambda m: m.get_type() == "STATUSTEXT" and "sign" in m.text, 3.0, "")
    except LinkError:
        raise LinkError("signing: the autopilot did not confirm SETUP_SIGNING within 3 s "
                        "(is signing already on with another key?)") from None
    out(args, g.statustexts[-1] if len(g.statustexts) > n else f"signing {args.action}")
    return 0


def cmd_mode(args, s):
    from contract.dialect import zagi
    g = s.gcs()
    if args.mode == "mission":
        g.command_ok(zagi.MAV_CMD_MISSION_START, 0, 0, what="mode mission")
    else:
        g.set_mode(MODE_NAMES[args.mode])
    out(args, f"mode {args.mode}: MAV_RESULT_ACCEPTED")
    return 0


def cmd_goto(args, s):
    from contract.dialect import zagi
    if not (-90 <= args.lat <= 90 and -180 <= args.lon <= 180 and math.isfinite(args.alt)):
        raise UsageError(f"goto {args.lat} {args.lon} {args.alt}: latitude/longitude out of range")
    s.gcs().command_int_ok(zagi.MAV_CMD_DO_REPOSITION, zagi.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, -1, 1, 0,
                           math.nan, int(round(args.lat * 1e7)), int(round(args.lon * 1e7)), args.alt,
                           what="goto")
    out(args, f"going to {args.lat:.7f}, {args.lon:.7f}, {args.alt:g} m above home: MAV_RESULT_ACCEPTED")
    return 0


def cmd_param(args, s):
    g = s.gcs()
    if args.action == "list":
        values = g.param_list(args.timeout)
        names = sorted(values)
        if args.json:
            print(json.dumps(values))
        else:
            from autopilot import load_param_table
            specs = load_param_table()
            for n in names:
                spec = specs.get(n)
                desc = f"  {spec.unit}: {spec.description}" if spec else ""
                print(f"{n:16s} {values[n]:<12g}{desc}")
        return 0
    if args.action == "get":
        v = g.param_get(args.name)
    else:
        v = g.param_set(args.name, args.value)
    out(args, f"{args.name} = {v:g}", {args.name: v})
    return 0


# -- faults --------------------------------------------------------------------------------------------
def _fault_spec(args):
    from contract.faults import AXIS_NAMES, FailureType, encode_kind_axis, kind_from_name, unit_from_name
    try:
        unit = unit_from_name(args.unit)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    word = args.type.strip().upper()
    if word in FailureType.__members__:
        ftype, kind = FailureType[word], 0
    else:
        try:
            kind = int(kind_from_name(args.type))
        except ValueError:
            raise UsageError(f"unknown fault type {args.type!r}: a FAILURE_TYPE "
                             f"({', '.join(t.name.lower() for t in FailureType)}) or a kind of docs/faults.md "
                             f"(bias, drift, freeze, noise, zero, spike, loe, stuck, motor_off, ...)") from None
        ftype = FailureType.WRONG
    axis = args.axis
    if axis is None:
        axis = 0
    elif axis.lower() in AXIS_NAMES:
        axis = AXIS_NAMES[axis.lower()]
    elif axis.isdigit():
        axis = int(axis)
    else:
        raise UsageError(f"--axis {args.axis!r}: choose from {', '.join(AXIS_NAMES)} or 0..3")
    mag = math.nan if args.magnitude is None else args.magnitude
    return unit, ftype, kind, encode_kind_axis(kind, axis), mag


def cmd_fault(args, s):
    from contract.dialect import zagi
    from contract.faults import FailureType, Kind, Unit, unit_from_name
    w = s.world()
    if args.action == "inject":
        unit, ftype, kind, p5, mag = _fault_spec(args)
        w.command_ok(zagi.MAV_CMD_INJECT_FAILURE, int(unit), int(ftype), args.instance_no, 0, p5, mag, args.duration,
                     what="fault inject")
        out(args, f"fault injected: {unit.name.lower()} {args.instance_no or 'all'} {args.type}: MAV_RESULT_ACCEPTED")
    elif args.action == "clear":
        if args.unit:
            try:
                unit = unit_from_name(args.unit)
            except ValueError as exc:
                raise UsageError(str(exc)) from None
            w.command_ok(zagi.MAV_CMD_INJECT_FAILURE, int(unit), int(FailureType.OK), args.instance_no, 0, 0, 0, 0,
                         what="fault clear")
        else:
            w.clear_faults()
        out(args, f"faults cleared: {args.unit or 'all units'}")
    else:
        t_end = time.monotonic() + 1.5               # the list comes at 1 Hz
        while time.monotonic() < t_end:
            w.poll()
            time.sleep(0.02)
        rows = [{"unit": Unit(f.unit).name.lower() if f.unit in Unit._value2member_map_ else f.unit,
                 "instance": f.instance, "axis": f.axis, "kind": Kind(f.kind).name.lower(),
                 "magnitude": f.magnitude, "start": f.start, "duration": f.duration} for f in w.faults]
        if args.json:
            print(json.dumps(rows))
        elif not rows:
            print("no active faults")
        else:
            for r in rows:
                print(f"{r['unit']}{r['instance']} axis {r['axis']} {r['kind']} {r['magnitude']:g} "
                      f"since {r['start']:.1f} s" + (f" for {r['duration']:g} s" if r["duration"] else ""))
    return 0


# -- watch ---------------------------------------------------------------------------------------------
def health_names(mask: int) -> list[str]:
    """MAV_SYS_STATUS_SENSOR bit names (short) set in ``mask``."""
    from contract.dialect import zagi
    names = []
    for value, entry in sorted(zagi.enums["MAV_SYS_STATUS_SENSOR"].items()):
        if value and mask & value and value & (value - 1) == 0:
            names.append(entry.name.replace("MAV_SYS_STATUS_SENSOR_", "").replace("MAV_SYS_STATUS_", "").lower())
    return names


def status_lines(g, w) -> list[str]:
    """The one screen of ``watch``, from the latest messages of both links."""
    from contract.modes import decode
    last = g.last
    hb, pos, vfr = last.get("HEARTBEAT"), last.get("GLOBAL_POSITION_INT"), last.get("VFR_HUD")
    cur, ss, est = last.get("MISSION_CURRENT"), last.get("SYS_STATUS"), last.get("ESTIMATOR_STATUS")
    mode = decode(hb.custom_mode) if hb else None
    armed = bool(hb.base_mode & 128) if hb else False
    lines = [f"mode {mode.value if mode else '?'}   {'ARMED' if armed else 'disarmed'}   "
             f"t {pos.time_boot_ms / 1000:.1f} s" if pos else "waiting for the autopilot ..."]
    if pos:
        lines.append(f"position {pos.lat * 1e-7:.6f} {pos.lon * 1e-7:.6f}   altitude {pos.relative_alt / 1000:.1f} m "
                     f"above home")
    if vfr:
        lines.append(f"airspeed {vfr.airspeed:.1f} m/s   groundspeed {vfr.groundspeed:.1f} m/s   "
                     f"heading {vfr.heading} deg   throttle {vfr.throttle} %")
    if cur:
        states = {1: "no mission", 2: "not started", 3: "active", 4: "paused", 5: "complete"}
        lines.append(f"mission item {cur.seq} of {max(cur.total - 1, 0)}   "
                     f"{states.get(getattr(cur, 'mission_state', 0), '')}")
    if ss:
        bad = health_names(ss.onboard_control_sensors_present & ~ss.onboard_control_sensors_health)
        lines.append(f"sensor health: {'all good' if not bad else 'UNHEALTHY ' + ', '.join(bad)}")
    if est:
        lines.append(f"estimator test ratios: vel {est.vel_ratio:.2f}  tas {est.tas_ratio:.2f}  "
                     f"(> 1: fault detected)")
    faults = [t for t in g.statustexts if "fault" in t or "faulty" in t][-3:]
    lines.append("detected: " + (" | ".join(faults) if faults else "nothing"))
    if w is not None:
        from contract.faults import Kind, Unit
        inj = [f"{Unit(f.unit).name.lower() if f.unit in Unit._value2member_map_ else f.unit}{f.instance} "
               f"{Kind(f.kind).name.lower()}" for f in w.faults]
        lines.append("injected: " + (", ".join(inj) if inj else "none"))
    return lines


def cmd_watch(args, s):
    g = s.gcs()
    try:
        w = s.world()
    except LinkError:
        w = None
    t_end = time.monotonic() + args.seconds if args.seconds else math.inf
    tty = sys.stdout.isatty() and not args.json
    while time.monotonic() < t_end:
        g.recv(0.5)
        if w is not None:
            w.poll()
        if args.json:
            print(json.dumps({"lines": status_lines(g, w)}))
        else:
            if tty:
                sys.stdout.write("\x1b[H\x1b[2J")
            print("\n".join(status_lines(g, w)))
            if not tty:
                print("--")
        sys.stdout.flush()
        if args.once:
            break
    return 0


# -- logs ------------------------------------------------------------------------------------------------
def cmd_log(args, s):
    if args.action == "export":
        return cmd_log_export(args)
    from .logsummary import summarize_tlog
    try:
        summary = summarize_tlog(args.file)
    except (OSError, ValueError) as exc:
        raise UsageError(f"{args.file}: {exc}") from None
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{args.file}: {summary['messages']} messages over {summary['duration']:.1f} s "
              f"(wall clock), {summary['damaged_at'] and 'damaged at byte ' + str(summary['damaged_at']) or 'intact'}")
        print(f"flight time {summary['flight_time']:.1f} s (simulation), modes {', '.join(summary['modes']) or '-'}, "
              f"armed {summary['armed_time']:.1f} s")
        print(f"max altitude {summary['max_alt']:.1f} m, max airspeed {summary['max_airspeed']:.1f} m/s, "
              f"mission items reached {summary['reached']}")
        for name, n in sorted(summary["counts"].items(), key=lambda kv: -kv[1])[:12]:
            print(f"  {name:28s} {n}")
        for t in summary["statustexts"][:30]:
            print(f"  STATUSTEXT {t}")
    return 0


def cmd_log_export(args):
    """The flight record (flight.ulg, or the run folder holding it) as CSV."""
    from contract.flightlog import export_csv
    src = args.file / "flight.ulg" if args.file.is_dir() else args.file
    if not src.exists():
        raise UsageError(f"{src}: no such flight record (zagi-autopilot writes flight.ulg in its --run-dir)")
    out = args.output or src.with_suffix(".csv")
    try:
        rows = export_csv(src, sys.stdout if str(out) == "-" else out)
    except BrokenPipeError:
        raise                                     # the reader of stdout went away: main() ends quietly
    except (OSError, ValueError, IndexError, KeyError) as exc:
        raise UsageError(f"{src}: not a readable flight record ({exc})") from None
    if str(out) != "-":
        if args.json:
            print(json.dumps({"source": str(src), "csv": str(out), "rows": rows}))
        else:
            print(f"{src}: {rows} rows -> {out}")
    return 0


# -- replay ------------------------------------------------------------------------------------------------
def cmd_replay(args, s):
    """The estimators re-run on a recorded flight (groundstation.replay)."""
    import time

    from .progress import ProgressBar
    from .replay import ReplayError, compare, plot, plot_ready
    kinds = None
    if args.est_type:
        try:
            kinds = [int(k) for k in args.est_type.split(",") if k.strip()]
        except ValueError:
            raise UsageError(f"--est-type {args.est_type!r}: give EST_TYPE numbers separated by commas (0,3,4,5)") from None
    params = {}
    for item in args.param:
        name, eq, value = item.partition("=")
        if not eq:
            raise UsageError(f"--param {item!r}: give NAME=VALUE")
        try:
            params[name.strip().upper()] = float(value)
        except ValueError:
            raise UsageError(f"--param {item!r}: {value!r} is not a number") from None
    bar = ProgressBar(100, "replay", "%", enabled=not args.json)
    t0 = time.monotonic()
    try:
        jobs = args.jobs or min(len(kinds or [0]), (os.cpu_count() or 2) + 1)
        cmp = compare(args.run_dir, kinds, params, args.inject, args.out, jobs=jobs,
                      progress=lambda f: bar.update(100 * f), meanwhile=None if args.no_plot else plot_ready)
    except ReplayError as exc:
        raise UsageError(str(exc)) from None
    wall = time.monotonic() - t0
    bar.update(100)
    out = Path(cmp["out"])
    figure = None if args.no_plot else plot(cmp, out / "replay.png")
    table = {lab: {k: v for k, v in row.items()} for lab, row in cmp["table"].items()}
    summary = {"run_dir": cmp["run_dir"], "out": cmp["out"], "inject": cmp["inject"], "fault_at": cmp["fault_at"],
               "frames": cmp["frames"], "sim_time": cmp["sim_time"], "wall_time": wall,
               "plot": str(figure) if figure else None, "table": table}
    (out / "replay.json").write_text(json.dumps(summary, indent=2))
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"replay of {cmp['run_dir']}: {cmp['frames']} frames ({cmp['sim_time']:.0f} s) in {wall:.1f} s"
          + (f"; injected {', '.join(cmp['inject'])}" if cmp["inject"] else ""))
    names = ["roll", "pitch", "yaw", "h", "airspeed"]
    print(f"  {'run':10s} {'estimator':10s} " + " ".join(f"{n:>8s}" for n in names)
          + f" {'reports':>7s} {'false':>5s} {'first after fault':>17s}")
    for lab, row in table.items():
        rms = row["rms"]
        cells = " ".join(f"{math.degrees(rms[n]) if n in ('roll', 'pitch', 'yaw') else rms[n]:8.3f}"
                         if n in rms else f"{'-':>8s}" for n in names)
        first = row["first_report"]
        first = "-" if first is None else (f"{first - cmp['fault_at']:+.2f} s" if cmp["fault_at"] is not None
                                           else f"{first:.2f} s")
        print(f"  {lab:10s} {row['estimator']:10s} {cells} {len(row['reports']):7d} {row['false_alarms']:5d} "
              f"{first:>17s}")
    print("  (RMS against truth.csv: roll, pitch, yaw in deg, h in m, airspeed in m/s)")
    for lab, row in table.items():
        for t, text in row["reports"][:6]:
            print(f"  {lab}: {t:9.2f} s  {text}")
    print(f"  {'records, ' if args.out else ''}replay.json{', replay.png' if figure else ''} in {out}")
    return 0


# -- scenarios and campaigns ---------------------------------------------------------------------------------
def cmd_run(args, s):
    from datetime import datetime, timezone
    from .runner import run_scenario
    from .scenario import ScenarioError, load_scenario
    rc = 0
    results = []
    for path in args.scenario:
        try:
            sc = load_scenario(path)
        except ScenarioError as exc:
            raise UsageError(str(exc)) from None
        run_dir = (args.run_dir / sc.name) if args.run_dir and len(args.scenario) > 1 else args.run_dir
        run_dir = run_dir or Path("runs") / f"{datetime.now(timezone.utc).strftime('%Y%m%dT%H%M%SZ')}-{sc.name}"
        result = run_scenario(sc, run_dir, args.instance, progress=not args.json and not args.quiet,
                              report=not args.no_report, engine=args.engine)
        results.append(result)
        if not args.json:
            print(format_result(result))
        if not result["passed"]:
            rc = 1
    if args.json:
        print(json.dumps(results if len(results) > 1 else results[0], default=str))
    return rc


def format_result(result: dict) -> str:
    rows = [("expectation", "limit", "measured", "result")]
    for c in result["checks"]:
        m = c["measured"]
        rows.append((c["label"], f"{c['limit']:g}", "-" if m is None else f"{m:.3g}",
                     "pass" if c["passed"] else "FAIL" + (f" ({c['note']})" if c["note"] else "")))
    widths = [max(len(r[i]) for r in rows) for i in range(3)]
    lines = [f"scenario {result['scenario']}: {'PASS' if result['passed'] else 'FAIL'}  "
             f"({result['sim_time']:.0f} s simulated in {result['wall_time']:.1f} s, "
             f"{result['realtime_factor']:.1f}x; {result['run_dir']})"]
    if result.get("error"):
        lines.append(f"  run stopped: {result['error']}")
    for r in rows:
        lines.append("  " + "  ".join(r[i].ljust(widths[i]) for i in range(3)) + "  " + r[3])
    return "\n".join(lines)


def cmd_campaign(args, s):
    from .campaign import CampaignError, format_table, parse_vary, run_campaign
    try:
        vary = parse_vary(args.vary)
        summary = run_campaign(args.scenario, seeds=args.seeds, jobs=args.jobs, vary=vary, out=args.out,
                               cluster=args.cluster, instance_base=args.instance, progress=not args.json,
                               first_seed=args.first_seed, run_limit=args.run_limit, engine=args.engine,
                               fetch_runs=not args.no_run_folders, chunk=args.chunk, resume=args.resume)
    except CampaignError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print(json.dumps(summary, default=str))
    else:
        print(format_table(summary))
        print(f"runs: {summary['csv']}; table: {summary['table']}; {summary['sim_time'] / 3600:.2f} flight hours in "
              f"{summary['wall_time']:.0f} s ({summary['flight_hours_per_hour']:.0f} flight hours per hour)")
    return 0 if summary["errors"] == 0 else 1


# -- the parser ------------------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="zagi-gcs", description=__doc__.splitlines()[0], epilog=EXAMPLES,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instance", type=int, default=0, help="stack instance N: its ports and system id 1+N (contract/ports.py), default 0")
    ap.add_argument("--gcs", metavar="URL", help="autopilot link: udpin:HOST:PORT (listen, the default "
                                                 "udpin:127.0.0.1:14540+10N) or udpout:HOST:PORT")
    ap.add_argument("--world", metavar="URL", help="SITL world endpoint (default udpout:127.0.0.1:14700+N)")
    ap.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for an endpoint (default 5)")
    ap.add_argument("--json", action="store_true", help="print machine-readable JSON")
    ap.add_argument("--signing-key", type=key_file_arg, metavar="FILE",
                    help="MAVLink 2 signing key file (64 hex digits or a passphrase, as MAVProxy's 'signing setup'): "
                         "everything sent is signed")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    m = sub.add_parser("mission", help="upload, download or clear the mission")
    msub = m.add_subparsers(dest="action", required=True, metavar="ACTION")
    up = msub.add_parser("upload", help="upload a .plan, QGC WPL 110 or CSV (lat, lon, alt[, speed]) file")
    up.add_argument("file", type=Path)
    down = msub.add_parser("download", help="download the mission (to FILE: .plan, or .waypoints for WPL)")
    down.add_argument("file", nargs="?")
    msub.add_parser("clear", help="clear the mission")
    m.set_defaults(func=cmd_mission)

    for layer, helptext in (("fence", "upload, download or clear the geofence (a .plan's geoFence)"),
                            ("rally", "upload, download or clear the rally points (a .plan's rallyPoints)")):
        lp = sub.add_parser(layer, help=helptext)
        lsub = lp.add_subparsers(dest="action", required=True, metavar="ACTION")
        lu = lsub.add_parser("upload", help=f"upload the {layer} of a QGroundControl .plan")
        lu.add_argument("file", type=Path)
        ld = lsub.add_parser("download", help=f"download the {layer} (to FILE: a .plan)")
        ld.add_argument("file", nargs="?")
        lsub.add_parser("clear", help=f"clear the {layer}")
        lp.set_defaults(func=cmd_plan_layer)

    sub.add_parser("arm", help="arm the vehicle").set_defaults(func=cmd_arm, force=False)
    da = sub.add_parser("disarm", help="disarm the vehicle (refused in flight without --force)")
    da.add_argument("--force", action="store_true",
                    help="disarm even in flight (MAVLink's 21196): the motor stops and the aircraft falls")
    da.set_defaults(func=cmd_arm)
    sg = sub.add_parser("signing", help="SETUP_SIGNING: give the autopilot the --signing-key, or turn signing off")
    sg.add_argument("action", choices=("setup", "off"))
    sg.set_defaults(func=cmd_signing)
    mo = sub.add_parser("mode", help="change the flight mode")
    mo.add_argument("mode", choices=sorted(MODE_NAMES))
    mo.set_defaults(func=cmd_mode)
    go = sub.add_parser("goto", help="fly to a point and orbit it (DO_REPOSITION)")
    go.add_argument("lat", type=float)
    go.add_argument("lon", type=float)
    go.add_argument("alt", type=float, help="m above home")
    go.set_defaults(func=cmd_goto)

    pa = sub.add_parser("param", help="list, get or set autopilot parameters")
    psub = pa.add_subparsers(dest="action", required=True, metavar="ACTION")
    psub.add_parser("list", help="every parameter with its value, unit and description")
    g = psub.add_parser("get", help="one parameter")
    g.add_argument("name")
    st = psub.add_parser("set", help="set one parameter (checked against its range)")
    st.add_argument("name")
    st.add_argument("value", type=float)
    pa.set_defaults(func=cmd_param)

    fa = sub.add_parser("fault", help="inject, clear or list SITL faults (MAV_CMD_INJECT_FAILURE)")
    fsub = fa.add_subparsers(dest="action", required=True, metavar="ACTION")
    fi = fsub.add_parser("inject", help="inject a fault (docs/faults.md)",
                         description="UNIT: gyro accel mag baro gps airspeed motor servo aoa aos attitude (or a "
                                     "FAILURE_UNIT number). TYPE: a FAILURE_TYPE (off stuck garbage wrong drift "
                                     "intermittent) or one of the book's kinds (bias drift loss_of_accuracy freeze "
                                     "calibration noise zero spike dropout intermittent loe stuck motor_off).")
    fi.add_argument("unit")
    fi.add_argument("type")
    fi.add_argument("--instance", dest="instance_no", type=int, default=1,
                    help="the unit's instance, 1-based; 0 = all (default 1). (The vehicle's is zagi-gcs --instance N, "
                         "before the command.)")
    fi.add_argument("--magnitude", type=float,
                    help="in the SI unit of the reading: " + ", ".join(
                        f"{u.name.lower()} {MAGNITUDE_UNITS[u] if MAGNITUDE_UNITS[u] != '1' else '(a fraction)'}" for u in MAGNITUDE_UNITS)
                    + " (a barometer's 12 Pa is about 1 m of height near sea level; default: the kind's default)")
    fi.add_argument("--axis", help="x y z, roll pitch yaw, n e d or 0..3 (default all)")
    fi.add_argument("--duration", type=float, default=0.0, help="s of simulation time (default until cleared)")
    fc = fsub.add_parser("clear", help="clear the faults of UNIT (default every unit)")
    fc.add_argument("unit", nargs="?")
    fc.add_argument("--instance", dest="instance_no", type=int, default=0,
                    help="the unit's instance, 1-based; 0 = all (default)")
    fsub.add_parser("list", help="the active faults")
    fa.set_defaults(func=cmd_fault)

    wa = sub.add_parser("watch", help="live one-screen status of the vehicle and the faults")
    wa.add_argument("--once", action="store_true", help="print one screen and exit")
    wa.add_argument("--seconds", type=float, default=0.0, help="stop after this many seconds (default: Ctrl-C)")
    wa.set_defaults(func=cmd_watch)

    lo = sub.add_parser("log", help="summaries of logs; the flight record as CSV")
    lsub = lo.add_subparsers(dest="action", required=True, metavar="ACTION")
    ls = lsub.add_parser("summary", help="what a .tlog holds: messages, modes, flight, STATUSTEXT")
    ls.add_argument("file", type=Path)
    le = lsub.add_parser("export", help="the flight record (flight.ulg, ULog) as CSV, a row every 40 ms (the record's vehicle_local_position samples)")
    le.add_argument("--csv", action="store_true", help="CSV (the only export format; accepted for clarity)")
    le.add_argument("file", type=Path, help="a flight.ulg, or the run folder holding it")
    le.add_argument("-o", "--output", type=Path, help="the CSV file (default: beside the record; - for stdout)")
    lo.set_defaults(func=cmd_log)

    rp = sub.add_parser("replay", help="re-run estimators on a recorded flight and compare them with the truth",
                        description="Reads RUN_DIR/flight.ulg (recorded with SDLOG_PROFILE 3, estimator replay), "
                                    "feeds every sensor frame to the estimators of --est-type (open loop: the "
                                    "flight is what it was), writes their records to --out and prints each one's "
                                    "RMS error against RUN_DIR/truth.csv, its fault reports and false alarms. With "
                                    "the flight's own parameters the estimates are the flight's, bit for bit.")
    rp.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run folder (or its flight.ulg)")
    rp.add_argument("--est-type", metavar="K,K,...", help="EST_TYPEs to replay (default: the flight's own)")
    rp.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="a parameter instead of the flight's (repeatable)")
    rp.add_argument("--inject", action="append", default=[], metavar="SPEC",
                    help="a sensor fault in the recorded stream (repeatable): unit=attitude,kind=bias,axis=pitch,"
                         "magnitude=0.05,at=30[,instance=1,duration=S] -- at: s after the mission's start")
    rp.add_argument("--out", type=Path, help="write each replay's flight record (EST_TYPE<k>.ulg) here, with replay.json "
                                              "and replay.png (default: only those two, in RUN_DIR/replay)")
    rp.add_argument("--jobs", type=int, help="worker processes (default: one more than the cores, at most one per "
                                             "pass: the estimators that share a navigation filter replay in one, "
                                             "the RAKF-bank in its own)")
    rp.add_argument("--no-plot", action="store_true", help="skip replay.png")
    rp.set_defaults(func=cmd_replay)

    ru = sub.add_parser("run", help="fly scenario files on a stack of their own and check them",
                        description="Starts zagi-sitl and zagi-autopilot in lockstep on --instance, flies each "
                                    "scenario, prints a pass/fail table and writes the run folder (tlog, "
                                    "flight record, truth, events, result.json, report.md with plots). "
                                    "Exit status 1 when an expectation fails.")
    ru.add_argument("scenario", nargs="+", type=Path)
    ru.add_argument("--run-dir", type=Path, help="run folder (default runs/<UTC time>-<name>)")
    ru.add_argument("--no-report", action="store_true", help="skip report.md and the plots")
    ru.add_argument("--quiet", action="store_true", help="no progress bar")
    ru.add_argument("--engine", choices=("stack", "batch"), default="stack",
                    help="stack: the real SITL and autopilot processes (default); batch: both in this process "
                         "without sockets, the same records, faster")
    ru.set_defaults(func=cmd_run)

    ca = sub.add_parser("campaign", help="run a scenario over seeds and variants in parallel; aggregate",
                        description="Runs SCENARIO for every seed and every combination of --vary values, J at "
                                    "a time on distinct port instances (or as tasks on a Dask cluster with "
                                    "--cluster), and writes runs.csv and table.md: detection delay, false "
                                    "alarms, isolation, path error and completion per variant.")
    ca.add_argument("scenario", type=Path)
    ca.add_argument("--seeds", type=int, default=10, help="seeds per variant (default 10)")
    ca.add_argument("--first-seed", type=int, default=0, help="first seed (default 0)")
    ca.add_argument("--jobs", type=int, default=2, help="stacks at a time (default 2)")
    ca.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2",
                    help="params.NAME or sim.KEY values to compare (repeatable); a list value with colons: sim.wind=0:0:0,0:4:0")
    ca.add_argument("--cluster", metavar="ADDRESS", help="Dask scheduler address (tcp://host:8786), or 'local' "
                                                         "for a LocalCluster of --jobs workers")
    ca.add_argument("--out", type=Path, help="campaign folder (default runs/campaign-<UTC time>-<name>)")
    ca.add_argument("--run-limit", type=float, metavar="S",
                    help="wall-clock seconds one run may take before it fails as a row with an error "
                         "(default: 120 s + 4x the scenario's simulated span)")
    ca.add_argument("--engine", choices=("batch", "stack"), default="batch",
                    help="batch: each run in one process, the world and the autopilot's core without sockets "
                         "(the same records as the stack's, much faster; default); stack: the real two "
                         "processes and their links")
    ca.add_argument("--chunk", type=int, metavar="N", help="with --cluster: runs per Dask task (default: a few per worker)")
    ca.add_argument("--no-run-folders", action="store_true",
                    help="with --cluster: bring back only the runs' rows, not their folders")
    ca.add_argument("--resume", action="store_true",
                    help="with --out: runs whose folder already holds their result (same scenario, seed and "
                         "parameters, no error) are read back, not flown again")
    ca.set_defaults(func=cmd_campaign)
    return ap


def main(argv=None) -> int:
    args = parse_args(build_parser(), argv)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))   # stop the stack's processes too
    s = Session(args)
    try:
        return args.func(args, s)
    except UsageError as exc:
        print(f"zagi-gcs: {exc}", file=sys.stderr)
        return 2
    except LinkError as exc:
        print(f"zagi-gcs: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return reader_gone()
    finally:
        s.close()


if __name__ == "__main__":
    sys.exit(main())
