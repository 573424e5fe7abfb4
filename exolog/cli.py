"""The ``exolog`` command line: parse, call one library function, print.

Exit codes (also in the README): 0 success; 2 a wrong option or argument;
3 a log that cannot be read (not MCAP, corrupt); 4 a log that lacks what the
command needs; 5 a data-quality problem under ``--strict``; 6 a wrong parameters
or device file. Errors are one line on stderr; warnings are lines starting with
``warning:`` on stderr; ``--json`` output goes to stdout.
"""

from __future__ import annotations

import functools
import json
import sys
from pathlib import Path
from typing import Any, Callable

import click

from .errors import ExologError
from .fileio import json_safe


def _progress() -> Callable[[int, int], None] | None:
    """A progress line on stderr when it is a terminal; nothing otherwise."""
    if not sys.stderr.isatty():
        return None

    def show(done: int, total: int) -> None:
        pct = 100.0 * done / total if total else 100.0
        sys.stderr.write(f"\rreading {pct:5.1f} %")
        if done >= total:
            sys.stderr.write("\r" + " " * 20 + "\r")
        sys.stderr.flush()

    return show


def _stage() -> Callable[[str], None] | None:
    """A line on stderr naming the stage of a long job, when stderr is a terminal."""
    if not sys.stderr.isatty():
        return None

    def show(message: str) -> None:
        sys.stderr.write(f"\r\033[K{message} ...")
        sys.stderr.flush()

    return show


def _bar(label: str) -> Callable[[int, int], None] | None:
    """A progress bar on stderr when it is a terminal; nothing otherwise."""
    if not sys.stderr.isatty():
        return None

    def show(done: int, total: int) -> None:
        width = 30
        filled = width * done // total if total else width
        sys.stderr.write(f"\r\033[K{label} [{'#' * filled}{' ' * (width - filled)}] "
                         f"{done}/{total}")
        if done >= total:
            sys.stderr.write("\r\033[K")
        sys.stderr.flush()

    return show


def _emit_json(obj: Any) -> None:
    click.echo(json.dumps(json_safe(obj), indent=2, ensure_ascii=False))


def _warn(lines: list[str]) -> None:
    for line in lines:
        click.echo(f"warning: {line}", err=True)


def _handle_errors(func: Callable[..., Any]) -> Callable[..., Any]:
    """Turn exolog's errors into one line on stderr and their exit code."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except ExologError as exc:
            click.echo(f"exolog: error: {exc}", err=True)
            sys.exit(exc.exit_code)
        except MemoryError:
            click.echo("exolog: error: out of memory", err=True)
            sys.exit(3)
        except OSError as exc:
            where = f"{exc.filename}: " if exc.filename else ""
            click.echo(f"exolog: error: {where}{exc.strerror or exc}", err=True)
            sys.exit(3)

    return wrapper


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="exolog")
def main() -> None:
    """Session logs of a hybrid elbow exoskeleton: inspect, re-simulate, simulate."""


LOG_ARG = click.argument("log", type=click.Path(dir_okay=False, path_type=Path))


def MAPPING_OPTS(func: Callable[..., Any]) -> Callable[..., Any]:  # noqa: N802 - a decorator
    """``--mapping FILE`` and ``--fact NAME=VALUE``: logs from other loggers."""
    func = click.option("--fact", "facts", multiple=True, metavar="NAME=VALUE",
                        help="A session fact the log lacks, e.g. load_kg=2, theta0_deg=15, "
                             "geometry.L1_m=0.05 (repeatable; overrides the mapping).")(func)
    return click.option("--mapping", "mapping", type=click.Path(dir_okay=False, path_type=Path),
                        help="Channel mapping (TOML) for a log that is not format v1: ROS 2 "
                             "bag, TDMS, CSV, LVM (see examples/mappings/).")(func)


def _open(log: Path, mapping: Path | None, facts: tuple[str, ...], strict: bool = False) -> Any:
    """Read LOG through its mapping (v1 without one), warnings on stderr."""
    from .io.mapping import parse_facts
    from .io.sources import open_log

    session = open_log(log, mapping=mapping, facts=parse_facts(facts), strict=strict,
                       progress=_progress())
    _warn(session.warnings)
    return session


@main.command()
@LOG_ARG
@click.option("--json", "as_json", is_flag=True, help="Print a JSON document on stdout.")
@click.option("--strict", is_flag=True, help="Treat data-quality problems as errors (exit 5).")
@MAPPING_OPTS
@_handle_errors
def info(log: Path, as_json: bool, strict: bool, mapping: Path | None,
         facts: tuple[str, ...]) -> None:
    """Topics, rates, gaps, bad samples and session facts of LOG."""
    from .io.ingest import describe_log, format_info
    from .io.mapping import parse_facts

    d = describe_log(log, strict=strict, mapping=mapping, facts=parse_facts(facts))
    _warn(d.get("warnings", []))
    if as_json:
        _emit_json(d)
    else:
        click.echo(format_info(d))


@main.command()
@LOG_ARG
@click.option("--controller", default="recorded", show_default=True,
              type=click.Choice(["recorded", "suboptimal-paper", "suboptimal", "pdg"]),
              help="Controller of the closed-loop run; 'recorded' is the session's own.")
@click.option("--params", "params_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Parameters file (TOML, [model] table) overriding the defaults.")
@click.option("--segment", "segment_s", default=0.5, show_default=True, type=float,
              help="Open-loop horizon in seconds: restart from the measured state this often.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON document on stdout.")
@click.option("--strict", is_flag=True, help="Treat data-quality problems as errors (exit 5).")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              help="Also write a copy of the session with the re-simulation as extra "
                   "channels (MCAP, for Foxglove's Plot panel).")
@MAPPING_OPTS
@_handle_errors
def resim(log: Path, controller: str, params_file: Path | None, segment_s: float,
          as_json: bool, strict: bool, output: Path | None, mapping: Path | None,
          facts: tuple[str, ...]) -> None:
    """Re-simulate LOG open loop (recorded inputs) and closed loop (recorded reference)."""
    from .analysis.resim import format_resim, resimulate

    session = _open(log, mapping, facts, strict=strict)
    result = resimulate(session, controller=controller, params_file=params_file,
                        segment_s=segment_s)
    _warn(result.warnings)
    if output is not None:
        from .io.convert import write_resim_mcap
        from .io.mapping import parse_facts

        written = write_resim_mcap(output, session, result, mapping=mapping,
                                   facts=parse_facts(facts))
        click.echo(f"wrote {written.output}: {written.copied_messages} messages of the "
                   f"session and {', '.join(f'{t} ({n})' for t, n in written.extra_messages.items()) or 'no re-simulation'}",
                   err=as_json)
    if as_json:
        _emit_json(result.to_dict())
    else:
        click.echo(format_resim(result))


@main.command()
@click.argument("scenario", type=click.Choice(["fig3", "lift", "excitation", "joystick"]))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              required=True, help="The log to write (MCAP).")
@click.option("--seed", default=0, show_default=True, type=int, help="Random seed.")
@click.option("--duration", "duration_s", type=float, default=None,
              help="Length in seconds (scenarios with a repeating pattern).")
@click.option("--controller", type=click.Choice(["suboptimal-paper", "suboptimal", "pdg"]),
              default=None, help="Controller of the simulated device (default: the scenario's).")
@click.option("--compression", type=click.Choice(["zstd", "lz4", "none"]), default="zstd",
              show_default=True)
@click.option("--json", "as_json", is_flag=True, help="Print the simulation's truth as JSON.")
@_handle_errors
def simulate(scenario: str, output: Path, seed: int, duration_s: float | None,
             controller: str | None, compression: str, as_json: bool) -> None:
    """Simulate SCENARIO on a device with realistic sensors and write a v1 log."""
    from .dynamics.scenarios import write_scenario

    if duration_s is not None and not duration_s > 0:
        raise click.BadParameter("must be positive", param_hint="--duration")
    sim = write_scenario(output, scenario, seed=seed, duration_s=duration_s,
                         controller=controller, compression=compression)
    if as_json:
        _emit_json(sim.truth)
    else:
        click.echo(f"wrote {output}: scenario {scenario}, seed {seed}, "
                   f"{sim.truth['duration_s']:.1f} s, controller {sim.truth['controller']}")


def _parse_fixed(values: tuple[str, ...]) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in values:
        name, sep, value = item.partition("=")
        if not sep:
            raise click.BadParameter(f"'{item}' is not NAME=VALUE", param_hint="--fixed")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            raise click.BadParameter(f"'{value}' in '{item}' is not a number",
                                     param_hint="--fixed") from None
    return out


@main.command()
@click.argument("logs", nargs=-1, required=True,
                type=click.Path(dir_okay=False, path_type=Path))
@click.option("--free", "free", default=None,
              help="Comma-separated parameters to estimate (default: all the data allow).")
@click.option("--fixed", "fixed", multiple=True, metavar="NAME=VALUE",
              help="Hold a parameter at a value (repeatable).")
@click.option("--method", type=click.Choice(["idim", "didim", "both"]), default="both",
              show_default=True)
@click.option("--validate", "validate", type=float, default=0.3, show_default=True,
              help="Fraction at the end of each log held out for validation.")
@click.option("--params", "params_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Parameters file with the known values to start from.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              help="Write the identified parameters as a parameters file (TOML).")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON document on stdout.")
@MAPPING_OPTS
@_handle_errors
def identify(logs: tuple[Path, ...], free: str | None, fixed: tuple[str, ...], method: str,
             validate: float, params_file: Path | None, output: Path | None,
             as_json: bool, mapping: Path | None, facts: tuple[str, ...]) -> None:
    """Identify inertia, friction and muscle gains from one or more LOGS."""
    from .analysis.identify import format_identification, identify_logs, write_params

    sessions = [_open(p, mapping, facts) for p in logs]
    free_names = [n.strip() for n in free.split(",") if n.strip()] if free else None
    result = identify_logs(sessions, free=free_names, fixed=_parse_fixed(fixed),
                           method=method, validate=validate, params_file=params_file,
                           progress=_progress())
    _warn(result.warnings)
    if output is not None:
        write_params(result, output)
    if as_json:
        _emit_json(result.to_dict())
    else:
        click.echo(format_identification(result))


DEVICE_OPT = click.option("--device", "device_file",
                          type=click.Path(dir_okay=False, path_type=Path),
                          help="Device file (TOML); `exolog device` prints the defaults.")
PARAMS_OPT = click.option("--params", "params_file",
                          type=click.Path(dir_okay=False, path_type=Path),
                          help="Parameters file (TOML), for example from `exolog identify -o`.")


@main.command()
@_handle_errors
def device() -> None:
    """Print the default device file (TOML), a file to start from."""
    from .analysis.device import default_device_toml

    click.echo(default_device_toml(), nl=False)


@main.command()
@LOG_ARG
@DEVICE_OPT
@PARAMS_OPT
@click.option("--json", "as_json", is_flag=True, help="Print a JSON document on stdout.")
@MAPPING_OPTS
@_handle_errors
def energy(log: Path, device_file: Path | None, params_file: Path | None,
           as_json: bool, mapping: Path | None, facts: tuple[str, ...]) -> None:
    """Energy of each actuator over LOG: air, exergy, electrical energy, by phase and cycle."""
    from .analysis.energy import format_energy, session_energy

    session = _open(log, mapping, facts)
    report = session_energy(session, device_file=device_file, params_file=params_file)
    _warn(report.warnings)
    if as_json:
        _emit_json(report.to_dict())
    else:
        click.echo(format_energy(report))


@main.command()
@LOG_ARG
@DEVICE_OPT
@click.option("--battery-Ah", "battery_Ah", type=float, help="Battery capacity, A·h.")
@click.option("--tank-L", "tank_L", type=float, help="Volume of one tank, L.")
@click.option("--tanks", "tanks", type=int, help="Number of tanks.")
@click.option("--tank-bar", "tank_bar", type=float, help="Tank gauge pressure at start, bar.")
@click.option("--min-supply-bar", "min_supply_bar", default="auto", show_default=True,
              help="Lowest usable supply pressure (gauge, bar), or 'auto'.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON document on stdout.")
@MAPPING_OPTS
@_handle_errors
def autonomy(log: Path, device_file: Path | None, battery_Ah: float | None,
             tank_L: float | None, tanks: int | None, tank_bar: float | None,
             min_supply_bar: str, as_json: bool, mapping: Path | None,
             facts: tuple[str, ...]) -> None:
    """How long the battery and the air last at LOG's measured consumption."""
    from .analysis.autonomy import format_autonomy, session_autonomy

    if min_supply_bar != "auto":
        try:
            min_supply: float | None = float(min_supply_bar)
        except ValueError:
            raise click.BadParameter("a number of bar or 'auto'",
                                     param_hint="--min-supply-bar") from None
    else:
        min_supply = None
    session = _open(log, mapping, facts)
    report = session_autonomy(session, device_file=device_file, battery_Ah=battery_Ah,
                              tank_L=tank_L, tanks=tanks, tank_bar=tank_bar,
                              min_supply_bar=min_supply)
    _warn(report.warnings)
    if as_json:
        _emit_json(report.to_dict())
    else:
        click.echo(format_autonomy(report))


@main.command()
@click.argument("task", type=click.Path(dir_okay=False, path_type=Path))
@PARAMS_OPT
@DEVICE_OPT
@click.option("--controller", default="suboptimal", show_default=True,
              type=click.Choice(["suboptimal-paper", "suboptimal", "pdg", "all"]))
@click.option("--samples", type=int, default=200, show_default=True,
              help="Parameter samples for the interval (with identified uncertainties).")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON document on stdout.")
@_handle_errors
def plan(task: Path, params_file: Path | None, device_file: Path | None, controller: str,
         samples: int, as_json: bool) -> None:
    """Simulate a planned TASK (TOML) and project the operating time."""
    from .analysis.plan import format_plan, run_plan

    if samples < 1:
        raise click.BadParameter("must be at least 1", param_hint="--samples")
    report = run_plan(task, params_file=params_file, device_file=device_file,
                      controller=controller, samples=samples, progress=_progress())
    _warn(report.warnings)
    if as_json:
        _emit_json(report.to_dict())
    else:
        click.echo(format_plan(report))


@main.command()
@click.argument("logs", nargs=-1, required=True,
                type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("report"), show_default=True, help="Directory to write into.")
@click.option("--format", "formats", default="html,pdf,json", show_default=True,
              help="Comma-separated: html, pdf, json.")
@PARAMS_OPT
@DEVICE_OPT
@click.option("--task", "task_file", type=click.Path(dir_okay=False, path_type=Path),
              help="A planned task (TOML) to forecast too.")
@MAPPING_OPTS
@_handle_errors
def report(logs: tuple[Path, ...], out_dir: Path, formats: str, params_file: Path | None,
           device_file: Path | None, task_file: Path | None, mapping: Path | None,
           facts: tuple[str, ...]) -> None:
    """The post-session report of LOGS: HTML, PDF and JSON in one directory."""
    from .io.mapping import parse_facts
    from .report.render import build_report

    outcome = build_report(list(logs), out_dir,
                           formats=tuple(f.strip() for f in formats.split(",") if f.strip()),
                           params_file=params_file, device_file=device_file,
                           task_file=task_file, progress=_progress(), mapping=mapping,
                           facts=parse_facts(facts), stage=_stage())
    if sys.stderr.isatty():
        sys.stderr.write("\r\033[K")
    _warn(outcome.warnings)
    for path in outcome.files.values():
        click.echo(f"wrote {path}")


@main.command()
@click.argument("source", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              required=True, help="The v1 log to write (MCAP).")
@click.option("--compression", type=click.Choice(["zstd", "lz4", "none"]), default="zstd",
              show_default=True)
@MAPPING_OPTS
@_handle_errors
def convert(source: Path, output: Path, compression: str, mapping: Path | None,
            facts: tuple[str, ...]) -> None:
    """Convert SOURCE (ROS 2 bag, TDMS, CSV, LVM, v1) to a v1 log."""
    from .io.convert import convert_log
    from .io.mapping import parse_facts

    res = convert_log(source, output, mapping=mapping, facts=parse_facts(facts),
                      compression=compression, progress=_progress())
    _warn(res.warnings)
    click.echo(f"wrote {res.output}: "
               + ", ".join(f"{t} ({n})" for t, n in res.messages.items()))


@main.command()
@LOG_ARG
@click.option("--to", "to", type=click.Choice(["csv", "parquet"]), required=True,
              help="Output format.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="File to write (default: LOG with the format's suffix).")
@MAPPING_OPTS
@_handle_errors
def export(log: Path, to: str, output: Path | None, mapping: Path | None,
           facts: tuple[str, ...]) -> None:
    """Write LOG's aligned series (10 ms grid, NaN at gaps) as CSV or Parquet."""
    from .io.convert import export_log

    session = _open(log, mapping, facts)
    res = export_log(session, output or log.with_suffix(f".{to}"), to=to)
    click.echo(f"wrote {res.output}: {res.rows} rows, {len(res.columns)} columns")


@main.command()
@click.argument("inputs", nargs=-1, required=True)
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              required=True, help="Folder for sessions.parquet, fleet.json and fleet.html.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Local worker processes (default: the machine's cores; 1 runs in "
                   "this process).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="An existing Dask scheduler, e.g. tcp://10.0.0.5:8786.")
@PARAMS_OPT
@DEVICE_OPT
@click.option("--force", is_flag=True, help="Analyse every session again, ignoring the "
                                            "existing table.")
@click.option("--level", type=float, default=0.05, show_default=True,
              help="Significance level of the trends (Holm-corrected per device).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON on stdout.")
@_handle_errors
def batch(inputs: tuple[str, ...], out_dir: Path, workers: int | None, scheduler: str | None,
          params_file: Path | None, device_file: Path | None, force: bool, level: float,
          as_json: bool) -> None:
    """Analyse many session logs (files, folders, globs) into a fleet table and trends."""
    from .report.fleet import build_fleet

    outcome = build_fleet(list(inputs), out_dir, workers=workers, scheduler=scheduler,
                          params_file=params_file, device_file=device_file, force=force,
                          level=level, progress=_bar("analysing"))
    _warn(outcome.warnings)
    if as_json:
        _emit_json(outcome.to_dict())
    else:
        for path in outcome.files.values():
            click.echo(f"wrote {path}")
        click.echo(outcome.summary_line())
