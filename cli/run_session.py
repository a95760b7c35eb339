"""``run-session STUDY.toml --participant 07 --out STUDY_DIR``: run one participant's session.

Thin wrapper over :func:`sim.session.run_session` with the web console
(:mod:`sim.session.console`), the haptic suit (:mod:`sim.session.suit`) and the
LSL markers (:mod:`sim.session.lsl`); see docs/session-guide.md. Resumable:
run the same line again after a crash and the session goes on at the first
unfinished trial.
"""

from __future__ import annotations

import argparse
import ipaddress
import logging
import sys
from collections.abc import Sequence

from ._common import OneLineParser, add_verbosity, main_for

logger = logging.getLogger("cli.run_session")


def _participant(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a participant number: {text!r}") from None
    if not 1 <= value <= 999:
        raise argparse.ArgumentTypeError(f"must be between 1 and 999, got {text}")
    return value


def build_parser() -> OneLineParser:
    p = OneLineParser(prog="run-session", description=__doc__.splitlines()[0].split(": ", 1)[1])
    p.add_argument("study", help="study TOML (e.g. studies/quick/study.toml)")
    p.add_argument("--participant", required=True, type=_participant,
                   help="participant number (its Latin-square row), e.g. 07")
    p.add_argument("--out", required=True,
                   help="study folder: new, empty, or one run-session made under the same config")
    p.add_argument("--input", choices=("console", "synthetic"), default="console",
                   help="who flies: a person at the web console (default), or the synthetic "
                        "operator on a simulated clock (a dry run of the protocol)")
    p.add_argument("--bind", default="127.0.0.1",
                   help="address the console listens on (default 127.0.0.1; another address "
                        "exposes it to that network, token-protected)")
    p.add_argument("--port", type=int, default=0, help="console port (default: any free port)")
    p.add_argument("--suit", choices=("none", "bhaptics"), default="none",
                   help="haptic suit driver (bhaptics: the bHaptics Player on this machine)")
    p.add_argument("--bhaptics-url", default=None, help="bHaptics Player socket "
                   "(default ws://127.0.0.1:15881/v2/feedbacks)")
    p.add_argument("--no-lsl", action="store_true", help="do not open the LSL marker outlets")
    p.add_argument("--no-practice", action="store_true", help="skip the practice trial")
    p.add_argument("--auto-start", action="store_true",
                   help="start every step without waiting for the experimenter's Start")
    add_verbosity(p)
    return p


def _check_bind(host: str) -> None:
    from nirsflow.errors import UserError

    try:
        addr = ipaddress.ip_address(host)
    except ValueError:
        raise UserError(f"--bind: {host!r} is not an IP address",
                        hint="give 127.0.0.1 (default) or this machine's address") from None
    if not addr.is_loopback:
        logger.warning("console bound to %s: anyone on that network with the URL's token can "
                       "drive the vehicle", host)


def _run(args: argparse.Namespace) -> int:
    logging.getLogger("OpenGL").setLevel(logging.WARNING)
    from nirsflow.errors import UserError
    from sim.session import (
        ScriptedControl,
        SimulatedClock,
        SyntheticPilot,
        WallClock,
        WallPacer,
        run_session,
    )
    from sim.session.taps import SuitTap, Taps
    from sim.study import load_study, participant_id

    config = load_study(args.study)
    if not 0 <= args.port < 65536:
        raise UserError(f"--port must be between 0 and 65535, got {args.port}")
    _check_bind(args.bind)
    pid = participant_id(args.participant)
    suit = None
    if args.suit == "bhaptics":
        from sim.session.suit import BHAPTICS_URL, BHapticsPlayerDriver

        suit = BHapticsPlayerDriver(args.bhaptics_url or BHAPTICS_URL)
    synthetic = args.input == "synthetic"
    clock = SimulatedClock() if synthetic else WallClock()
    lsl = None
    if not args.no_lsl:
        from sim.session.lsl import LslMarkerTap

        lsl = LslMarkerTap(pid, clock)
    server = None
    try:
        if synthetic:
            control = ScriptedControl()
            result = run_session(config, args.out, args.participant,
                                 pilot_factory=lambda step, spec: SyntheticPilot(),
                                 control=control, clock=clock,
                                 tap=Taps(lsl, SuitTap(suit) if suit else None),
                                 practice=not args.no_practice,
                                 inputs=[("study config", args.study)])
        else:
            from sim.session.console import (
                ConsoleControl,
                ConsolePilot,
                ConsoleServer,
                ConsoleState,
                ConsoleTap,
            )

            state = ConsoleState(pid)
            server = ConsoleServer(state, host=args.bind, port=args.port).start()
            print(f"operator page:     {server.url('operator')}", flush=True)
            print(f"experimenter page: {server.url('experimenter')}", flush=True)
            control = ConsoleControl(state, auto_start=args.auto_start)
            result = run_session(
                config, args.out, args.participant,
                pilot_factory=lambda step, spec: ConsolePilot(state), control=control, clock=clock,
                tap=Taps(ConsoleTap(state), lsl, SuitTap(suit) if suit else None),
                practice=not args.no_practice, render=True,
                pacer_factory=lambda step, ctl: WallPacer(lambda: ctl.keep_going(step, 0.0)),
                inputs=[("study config", args.study)])
            control.finish()
    finally:
        if server is not None:
            server.close()
        if suit is not None:
            suit.close()
        if lsl is not None:
            lsl.close()
    trials = [k for k in result.done if k.startswith("trial-")]
    print(f"{result.participant_id}: {len(trials)} of {len(result.record['order'])} trials done "
          f"in {args.out}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``run-session`` console script."""
    return main_for(build_parser, _run, argv)


if __name__ == "__main__":
    sys.exit(main())
