"""``twin serve`` and ``twin sil-client``: the twin as the rig of a controller elsewhere.

``twin serve`` runs a scenario as ``twin run`` does, with the controller across a UDP
socket (``twin.sil.remote``); ``twin sil-client`` is the rig's computer running a twin
controller against it (``twin.sil.client``).  Protocol and modes: docs/sil.md.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import ipaddress
import socket
import sys
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING

from twin.cli.common import plant_record, run_values
from twin.cli.exits import fail_usage, print_trace, refuse

if TYPE_CHECKING:
    from twin.sil.remote import Remote

#: Samples run before listening, so the first period of the served run loads nothing.
WARM_UP_SAMPLES = 10
#: The default ``--listen``: the loopback address, a port the system picks.
DEFAULT_LISTEN = ("127.0.0.1", 0)


def address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` as (host, port) (argparse type; one line on a bad one)."""
    host, sep, port = str(text).rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT (port 0-65535), got {text!r}")
    return host.strip("[]"), int(port)


def _loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(socket.gethostbyname(host)).is_loopback
    except (OSError, ValueError):
        return False


def serve_command(args: argparse.Namespace) -> int:
    """``twin serve SCENARIO``: the scenario with its controller across the wire."""
    from twin.cli import output
    from twin.plant.arm import load_arm
    from twin.scenarios.controllers import ControllerSpec, parse_controller
    from twin.scenarios.parameters import is_ctrl
    from twin.scenarios.registry import get_scenario
    from twin.scenarios.runs import assemble, run_scenario
    from twin.sil.remote import Link, Remote, over_sil, wire_for
    from twin.sim.contract import ControllerError

    scenario = get_scenario(args.scenario)
    span = scenario.duration if args.duration is None else args.duration
    try:
        arm = load_arm(args.arm)
        values = run_values(args)
        ctrl = [k for k in values if is_ctrl(k)]
        if ctrl:
            raise ValueError(f"--set {ctrl[0]}: controller keywords belong to the client")
        if scenario.payload:
            raise ValueError(f"{args.scenario} runs a nominal twin beside each run: not over SIL")
        a = assemble(
            scenario,
            parse_controller("none"),
            [values],
            [args.seed],
            duration=span,
            faults=args.fault,
            arm=arm,
        )
        why = over_sil(a.runs[0].config)
        if why is not None:
            raise ValueError(f"the plant cannot run over the wire: {why}")
        _warm_up(args.scenario, arm, a.runs[0].config.sample_rate_hz)
        sock = _bind(args.listen)
    except ValueError as err:
        return fail_usage("serve", str(err))
    except OSError as err:
        return fail_usage("serve", f"--listen {args.listen[0]}:{args.listen[1]}: {err.strerror}")
    host, port = sock.getsockname()[:2]
    print(f"listening on {host}:{port}", flush=True)
    if not _loopback(args.listen[0]):
        print(f"twin serve: warning: {host} is reachable from other machines", file=sys.stderr)
    n = round(span * a.runs[0].config.sample_rate_hz)
    link = Link(sock, args.mode, args.timeout, args.connect_timeout, args.spin_us * 1e-6)
    remote = Remote(
        link, wire_for(a.runs[0].config, arm, a.states[0, : arm.n]), n, locked=args.locked_at_start
    )
    spec = ControllerSpec("remote", "remote", lambda: remote)
    start = time.perf_counter()
    try:
        with _no_gc(args.mode == "realtime"):
            done = run_scenario(
                args.scenario,
                [spec],
                duration=args.duration,
                seed=args.seed,
                values=values,
                faults=args.fault,
                arm=arm,
            )
    except ControllerError as err:  # at sample 0: no hello, or silence
        remote.close()
        sock.close()
        print(f"twin serve: {_cause(remote, err)}", file=sys.stderr)
        return 1
    finally:
        remote.close()
    sock.close()
    stats = remote.stats()
    extra = {"sil": stats}
    output.write_run(
        done, args.json, args.npz, rrd_path=args.rrd, plant_file=plant_record(args), extra=extra
    )
    if args.log is not None:
        from twin.cli.run import write_rig_log

        result = done.failure.error.result if done.failure else done.runs["remote"].result
        write_rig_log(args.log, result, {"scenario": args.scenario, "controller": "sil"})
    wall = time.perf_counter() - (remote.hello_at or start)  # the exchange, from the hello
    print(
        _summary(
            stats, span if done.failure is None else stats["samples"] / remote.wire.rate, wall
        ),
        file=sys.stderr,
    )
    if done.failure is not None:
        print(f"twin serve: {_cause(remote, done.failure.error)}", file=sys.stderr)
        return 1
    print(output.format_metrics(done))
    output.print_run_notes("serve", done)
    return 0


@contextlib.contextmanager
def _no_gc(on: bool) -> Iterator[None]:
    """Real time: no garbage collection during the run (a full collection takes ms)."""
    if not on or not gc.isenabled():
        yield
        return
    gc.collect()
    gc.freeze()  # what exists now is never scanned again
    gc.disable()
    try:
        yield
    finally:
        gc.enable()
        gc.unfreeze()


def _warm_up(scenario: str, arm: object, rate: float) -> None:
    """A few periods (at ``rate`` [Hz]) with no controller: the kernels load before."""
    from twin.scenarios.runs import run_scenario

    run_scenario(scenario, ["none"], duration=WARM_UP_SAMPLES / rate, arm=arm)


def _resolve(address: tuple[str, int]) -> tuple[str, int]:
    """The numeric (IPv4, port) of a HOST:PORT, resolved once (not at every send).

    Raises:
        ValueError: The name does not resolve (bad usage, one line).
    """
    try:
        found = socket.getaddrinfo(address[0], address[1], socket.AF_INET, socket.SOCK_DGRAM)
    except OSError as err:
        raise ValueError(f"{address[0]}:{address[1]}: {err.strerror or err}") from None
    return found[0][4][:2]


def _bind(listen: tuple[str, int]) -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(listen)
    except OSError:
        sock.close()
        raise
    return sock


def _cause(remote: Remote, err: object) -> str:
    """The silence line when the controller fell silent, else the failure as it is."""
    return remote.silence or f"simulation failed: {err}"


def _summary(stats: dict, simulated: float, wall: float) -> str:
    """One line: samples, misses, rejections, round trip, speed."""
    rejected = sum(stats["rejected"].values())
    lat = stats["latency_us"]
    late = f" (+ {stats['late_frames']} late frames)" if stats.get("late_frames") else ""
    line = (
        f"{stats['mode']}: {stats['samples']} samples, {stats['misses']} missed{late}, "
        f"{rejected} rejected; round trip p50 {lat['p50']:.0f} us, p99 {lat['p99']:.0f} us"
    )
    if "pacing_us" in stats:
        line += f"; frames within {stats['pacing_us']['p99']:.0f} us p99 of their time"
    return line + f"; {simulated / wall:.2f}x real time" if wall > 0 else line


def sil_client_command(args: argparse.Namespace) -> int:
    """``twin sil-client HOST:PORT --controller SPEC``: a twin controller as the computer."""
    from twin.cli import output
    from twin.plant.arm import load_arm
    from twin.scenarios.controllers import parse_controller
    from twin.scenarios.registry import get_scenario
    from twin.scenarios.runs import assemble, values_for
    from twin.sil.client import Client, ClientError
    from twin.sim.contract import ControllerError

    scenario = get_scenario(args.scenario)
    span = scenario.duration if args.duration is None else args.duration
    try:
        arm = load_arm(args.arm)
        spec = parse_controller(args.controller).for_arm(arm)
        values = values_for(spec, scenario, run_values(args))
        a = assemble(scenario, spec, [values], [0], duration=span, arm=arm)
        n = round(span * a.runs[0].config.sample_rate_hz)
        client = Client(_resolve(args.address), a, n, args.timeout, args.spin_us * 1e-6)
    except (ValueError, ControllerError) as err:
        return refuse("sil-client", err, args.debug)
    try:
        result = client.run()
    except ClientError as err:
        print(f"twin sil-client: {err}", file=sys.stderr)
        print_trace(err, args.debug)
        return 1
    if args.npz is not None:
        prefix = spec.name
        output.write_npz(args.npz, {f"{prefix}/{k}": v for k, v in result.log.items()})
    print(f"twin sil-client: {result.samples} samples answered", file=sys.stderr)
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The ``serve`` and ``sil-client`` subcommands."""
    from twin.cli import args as args_t
    from twin.cli.parser import arm_option, debug_option, fault_option, plant_option, set_option
    from twin.scenarios.registry import SCENARIOS
    from twin.sil.remote import MODES

    serve = sub.add_parser("serve", help="run a scenario with its controller across UDP (SIL)")
    serve.add_argument("scenario", choices=list(SCENARIOS), help="scenario name (see twin list)")
    set_option(serve, "plant values (the controller's keywords go to the client)")
    fault_option(serve)
    plant_option(serve, "--set overrides them")
    arm_option(serve)
    serve.add_argument("--duration", type=args_t.duration, help="simulated seconds")
    serve.add_argument("--seed", type=args_t.seed, default=0, help="random seed (default 0)")
    serve.add_argument(
        "--listen",
        type=address,
        default=DEFAULT_LISTEN,
        metavar="HOST:PORT",
        help="where to listen (default 127.0.0.1:0, a free port, printed first as "
        "'listening on HOST:PORT'; another host's address only when given, with a warning)",
    )
    serve.add_argument(
        "--mode",
        choices=MODES,
        default="lockstep",
        help="lockstep: wait for each command (deterministic); realtime: "
        "frames paced at the sample rate by the wall clock (default lockstep)",
    )
    serve.add_argument(
        "--timeout",
        type=args_t.duration,
        default=1.0,
        metavar="S",
        help="silence of the controller that ends the run (default 1 s)",
    )
    serve.add_argument(
        "--connect-timeout",
        type=args_t.duration,
        default=60.0,
        metavar="S",
        help="how long to wait for the controller's hello (default 60 s)",
    )
    serve.add_argument(
        "--locked-at-start",
        action="store_true",
        help="the brakes start engaged (a controller declaring elbow_locked_at_start, e.g. pd)",
    )
    _spin_option(serve)
    serve.add_argument("--json", type=args_t.json_out, help="metrics and SIL figures as JSON")
    serve.add_argument("--npz", type=args_t.npz_out, help="the full log as .npz")
    serve.add_argument("--rrd", type=args_t.rrd_out, help="a Rerun recording (.rrd)")
    serve.add_argument(
        "--log",
        type=args_t.log_out,
        metavar="RIG.csv",
        help="the run as a rig log (.csv or .npz, docs/rig-logs.md)",
    )

    client = sub.add_parser("sil-client", help="run a twin controller against a twin serve")
    client.add_argument("address", type=address, metavar="HOST:PORT", help="the twin serve")
    client.add_argument(
        "--controller",
        required=True,
        metavar="SPEC",
        help="a built-in name, package.module:Class or path/to/file.py:Class",
    )
    client.add_argument(
        "--scenario",
        choices=list(SCENARIOS),
        default="tracking",
        help="the scenario the twin serves (default tracking)",
    )
    set_option(client, "the same plant values as the serve, and ctrl.NAME keywords")
    plant_option(client, "--set overrides them")
    arm_option(client)
    client.add_argument(
        "--duration",
        type=args_t.duration,
        help="simulated seconds, as given to the serve (the reference's check)",
    )
    client.add_argument(
        "--timeout",
        type=args_t.duration,
        default=1.0,
        metavar="S",
        help="silence of the twin that ends the client (default 1 s)",
    )
    _spin_option(client)
    client.add_argument(
        "--npz",
        type=args_t.npz_out,
        help="the computer's channels (readings, references, u_cmd, telemetry)",
    )
    debug_option(client, command=True)


def _spin_option(parser: argparse.ArgumentParser) -> None:
    from twin.sil.remote import SPIN_S_DEFAULT

    parser.add_argument(
        "--spin-us",
        type=_micros,
        default=round(SPIN_S_DEFAULT * 1e6),
        metavar="US",
        help="poll the socket this long before blocking (default %(default)s us: no "
        "wake-up delay, a busy core while waiting; 0 on a loaded machine)",
    )


def _micros(text: str) -> int:
    if not text.isdigit():
        raise argparse.ArgumentTypeError(f"expected a whole number of microseconds, got {text!r}")
    return int(text)
