"""``zagi-autopilot``: the Zagi's autopilot process (HIL link to zagi-sitl, GCS link to QGC/MAVSDK).

Examples::

    zagi-autopilot                                 # instance 0: HIL 4560, GCS 14550/14540
    zagi-autopilot --instance 2 --params my.params --autopilot-type px4
    zagi-autopilot --model zagi-e1                 # believe the airframe is the Zagi E1
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from datetime import datetime, timezone
from pathlib import Path

from contract.dialect import zagi
from contract.cmdline import home_arg, parse_args
from contract.ports import GCS_API_PORT, GCS_QGC_PORT, HIL_PORT, port
from contract.signing import new_key_file_arg
from zagi_airframe import DEFAULT_AIRFRAME, load_airframe


def _instance(text):
    v = int(text)
    if not 0 <= v <= 99:
        raise argparse.ArgumentTypeError(f"instance must be 0..99, got {text!r}")
    return v


def build_parser():
    ap = argparse.ArgumentParser(prog="zagi-autopilot", description=__doc__.splitlines()[0],
                                 epilog=__doc__.split("Examples::", 1)[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--instance", type=_instance, default=0, help="instance N: its ports and system id 1+N (contract/ports.py), default 0")
    ap.add_argument("--params", type=Path, metavar="FILE",
                    help="parameter file (NAME VALUE lines): loaded at start if it exists, saved on every change")
    ap.add_argument("--autopilot-type", choices=("generic", "px4"), default="px4",
                    help="HEARTBEAT autopilot type: px4 (default), so QGroundControl's PX4 plugin offers its "
                         "mode menu and mission start, or generic")
    ap.add_argument("--model", default=DEFAULT_AIRFRAME, metavar="book|zagi-e1|FILE",
                    help="the airframe model the autopilot assumes: the book filters predict with it and the "
                         f"LQR designs on it (default {DEFAULT_AIRFRAME}, what zagi-sitl flies by default; "
                         "a .toml path for your own)")
    ap.add_argument("--home", type=home_arg, metavar="LAT,LON,ALT",
                    help="home position (deg, deg, m MSL); default: the first GPS fix")
    ap.add_argument("--run-dir", type=Path, metavar="DIR",
                    help="folder for gcs.tlog and flight.ulg (default runs/<UTC time>-autopilot)")
    ap.add_argument("--no-record", action="store_true", help="do not write the per-step flight record")
    ap.add_argument("--signing-key", type=new_key_file_arg, metavar="FILE",
                    help="MAVLink 2 signing: a file with 64 hex digits or a passphrase (its SHA-256, as MAVProxy's "
                         "'signing setup' and QGroundControl derive it). The GCS and HIL links sign and refuse "
                         "unsigned writes; a SETUP_SIGNING received is saved here")
    ap.add_argument("--state", type=Path, metavar="DIR",
                    help="state folder (like PX4's dataman): mission, home and the flight (armed, mode, item) "
                         "saved atomically when they change; at start the mission and home are loaded and an "
                         "armed flight that the SITL is still flying is resumed")
    ap.add_argument("--duration", type=float, help="stop after this many wall-clock seconds")
    ap.add_argument("--json", action="store_true", help="print the exit summary as JSON")
    return ap


def main(argv=None) -> int:
    from .core import FlightCore
    from .params import ParamError, ParamStore
    from .server import AutopilotServer
    args = parse_args(build_parser(), argv)
    params = ParamStore()
    if args.params and args.params.exists():
        try:
            n = params.load_file(args.params)
        except ParamError as exc:
            print(f"zagi-autopilot: {exc}", file=sys.stderr)
            return 2
        print(f"zagi-autopilot: {n} parameters from {args.params}")
    run_dir = args.run_dir or Path("runs") / (datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ") + "-autopilot")
    try:
        model = load_airframe(args.model)
    except ValueError as exc:
        print(f"zagi-autopilot: --model: {exc}", file=sys.stderr)
        return 2
    key_file, key = args.signing_key if args.signing_key is not None else (None, None)
    if key_file is not None and key is None:
        print(f"zagi-autopilot: signing key file {key_file} does not exist: signing off until a "
              "SETUP_SIGNING arrives (it will be saved there)", file=sys.stderr)
    saved = None
    if args.state is not None:
        from .state import StateError, load
        try:
            saved = load(args.state)
        except StateError as exc:
            print(f"zagi-autopilot: --state: {exc}", file=sys.stderr)
            return 2
    core = FlightCore(params, home=args.home, model=model)
    ap_type = zagi.MAV_AUTOPILOT_PX4 if args.autopilot_type == "px4" else zagi.MAV_AUTOPILOT_GENERIC
    log = (lambda *a: print(*a, file=sys.stderr)) if args.json else print
    try:
        server = AutopilotServer(core, params, args.instance, ap_type, run_dir, args.params,
                                 record=not args.no_record, log=log, signing_key=key, key_file=key_file,
                                 state_dir=args.state, saved_state=saved)
    except OSError as exc:
        print(f"zagi-autopilot: cannot open the links: {exc} (another autopilot on this instance? try --instance N)",
              file=sys.stderr)
        return 2
    log(f"zagi-autopilot: airframe model {model.name}; HIL on 127.0.0.1:{port(HIL_PORT, args.instance)}, GCS to "
        f"127.0.0.1:{port(GCS_QGC_PORT, args.instance)} (QGroundControl) and "
        f"127.0.0.1:{port(GCS_API_PORT, args.instance)} (API); logs in {run_dir}"
        + ("; MAVLink 2 signing on" if key is not None else ""))
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, server.stop)
    try:
        stats = server.run(args.duration)
    finally:
        server.close()
    if server.frame_time.frames:
        log(f"zagi-autopilot: {server.frame_time.summary()}")
    if args.json:
        print(json.dumps(stats))
    return 0


if __name__ == "__main__":
    sys.exit(main())
