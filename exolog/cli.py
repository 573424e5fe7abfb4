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
import math
import sys
from pathlib import Path
from typing import Any, Callable

import click

from .errors import ExologError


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


def _clean(obj: Any) -> Any:
    """JSON has no NaN: turn non-finite floats into null, recursively."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def _emit_json(obj: Any) -> None:
    click.echo(json.dumps(_clean(obj), indent=2, ensure_ascii=False))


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


@main.command()
@LOG_ARG
@click.option("--json", "as_json", is_flag=True, help="Print a JSON document on stdout.")
@click.option("--strict", is_flag=True, help="Treat data-quality problems as errors (exit 5).")
@_handle_errors
def info(log: Path, as_json: bool, strict: bool) -> None:
    """Topics, rates, gaps, bad samples and session facts of LOG."""
    from .ingest import describe_log, format_info

    d = describe_log(log, strict=strict)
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
@_handle_errors
def resim(log: Path, controller: str, params_file: Path | None, segment_s: float,
          as_json: bool, strict: bool) -> None:
    """Re-simulate LOG open loop (recorded inputs) and closed loop (recorded reference)."""
    from .ingest import read_log
    from .resim import format_resim, resimulate

    session = read_log(log, strict=strict, progress=_progress())
    _warn(session.warnings)
    result = resimulate(session, controller=controller, params_file=params_file,
                        segment_s=segment_s)
    _warn(result.warnings)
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
    from .scenarios import write_scenario

    if duration_s is not None and not duration_s > 0:
        raise click.BadParameter("must be positive", param_hint="--duration")
    sim = write_scenario(output, scenario, seed=seed, duration_s=duration_s,
                         controller=controller, compression=compression)
    if as_json:
        _emit_json(sim.truth)
    else:
        click.echo(f"wrote {output}: scenario {scenario}, seed {seed}, "
                   f"{sim.truth['duration_s']:.1f} s, controller {sim.truth['controller']}")
