"""The ``exolog`` command line: parse, call one library function, print.

Exit codes (also in the README): 0 success; 1 an internal error (a bug: one line,
``EXOLOG_DEBUG=1`` shows the traceback); 2 a wrong option or argument, or an output
that cannot go where it was asked (an input's name, a missing or read-only folder);
3 a log that cannot be read (not MCAP, corrupt); 4 a log that lacks what the command
needs; 5 a data-quality problem under ``--strict``, or session facts no device can
have; 6 a wrong parameters, device, task or mapping file; 7 an output that could not
be stored (disk full). Errors are one line on stderr; warnings are lines starting
with ``warning:`` on stderr; ``--json`` output goes to stdout.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import functools
import gc
import json
import logging
import math
import os
import sys
import traceback
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator

import click

from .app.batch.local import DEFAULT_LOCAL, LOCAL_BACKENDS
from .errors import ExologError, OutputError
from .fileio import check_output_folder, input_behind, json_safe, protect_inputs, refuse_inputs

if TYPE_CHECKING:
    from .analysis.plan import PlanReport

#: What ``report --format`` writes.
REPORT_FORMATS = ("html", "pdf", "json")
#: Keyword arguments of the commands that name files the command reads.
INPUT_ARGS = ("log", "logs", "source", "task", "params_file", "device_file", "task_file",
              "mapping", "from_log")


def _progress(label: str = "reading") -> Callable[[int, int], None] | None:
    """A progress line on stderr when it is a terminal; nothing otherwise."""
    if not sys.stderr.isatty():
        return None

    def show(done: int, total: int) -> None:
        pct = 100.0 * done / total if total else 100.0
        sys.stderr.write(f"\r{label} {pct:5.1f} %")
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


def _inputs(kwargs: dict[str, Any]) -> list[Path]:
    """The files a command's arguments name as inputs."""
    out: list[Path] = []
    for key in INPUT_ARGS:
        v = kwargs.get(key)
        if isinstance(v, (list, tuple)):
            out.extend(Path(x) for x in v)
        elif v is not None:
            out.append(Path(v))
    return out


def _one_line(text: object, limit: int = 300) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit - 1] + "…"


@contextlib.contextmanager
def _quiet_libraries() -> Iterator[None]:
    """No Python warnings nor library log lines on a user's stderr (EXOLOG_DEBUG shows them).

    exolog reports what matters as its own ``warning:`` lines; a numpy
    ``RuntimeWarning`` or an nptdms ``WARNING`` is noise there, and ends up
    interleaved with the one-line messages scripts read.
    """
    if os.environ.get("EXOLOG_DEBUG"):
        yield
        return
    nptdms = logging.getLogger("nptdms")
    level = nptdms.level
    nptdms.setLevel(logging.CRITICAL)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield
    finally:
        nptdms.setLevel(level)


def _internal_error(exc: BaseException, inputs: list[Path]) -> None:
    """The last resort: one line naming what was being processed, then exit 1."""
    if os.environ.get("EXOLOG_DEBUG"):
        traceback.print_exc(file=sys.stderr)
    where = f" while processing {', '.join(map(str, inputs))}" if inputs else ""
    click.echo(f"exolog: internal error{where}: {type(exc).__name__}: {_one_line(exc)}; "
               "this is a bug in exolog, please report it with the command line "
               "(EXOLOG_DEBUG=1 shows the traceback)", err=True)
    sys.exit(1)


def _handle_errors(func: Callable[..., Any]) -> Callable[..., Any]:
    """Turn exolog's errors into one line on stderr and their exit code.

    The command's input files are protected for its duration: no output it writes
    may replace one of them (:func:`exolog.fileio.protect_inputs`). Anything that is
    not an exolog error is a bug; it becomes the one-line "internal error".
    """

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        inputs = _inputs(kwargs)
        try:
            with _quiet_libraries(), protect_inputs(inputs):
                return func(*args, **kwargs)
        except ExologError as exc:
            click.echo(f"exolog: error: {_one_line(exc, 1000)}", err=True)
            sys.exit(exc.exit_code)
        except (click.exceptions.ClickException, click.exceptions.Exit, click.Abort):
            raise
        except MemoryError:
            where = f" processing {', '.join(map(str, inputs))}" if inputs else ""
            click.echo(f"exolog: error: out of memory{where}", err=True)
            sys.exit(3)
        except OSError as exc:
            if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG):
                where = f"cannot write {exc.filename}: " if exc.filename else ""
                click.echo(f"exolog: error: {where}{exc.strerror}; nothing was written",
                           err=True)
                sys.exit(OutputError.exit_code)
            where = f"{exc.filename}: " if exc.filename else ""
            click.echo(f"exolog: error: {where}cannot read ({exc.strerror or exc})", err=True)
            sys.exit(3)
        except (Exception, RecursionError) as exc:  # noqa: BLE001 - the last resort
            _internal_error(exc, inputs)

    return wrapper


class Bounded(click.ParamType):
    """A finite number within ``[lo, hi]``; the message says the range and the unit."""

    name = "number"

    def __init__(self, lo: float, hi: float, unit: str = "", integer: bool = False,
                 lo_open: bool = False) -> None:
        self.lo, self.hi, self.unit, self.integer, self.lo_open = lo, hi, unit, integer, lo_open
        if integer:
            self.name = "integer"

    def convert(self, value: Any, param: Any, ctx: Any) -> float | int:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            x = value
        else:
            try:
                x = int(value) if self.integer else float(value)
            except (TypeError, ValueError):
                self.fail(f"{value!r} is not {'a whole number' if self.integer else 'a number'}",
                          param, ctx)
        low_ok = x > self.lo if self.lo_open else x >= self.lo
        if not (math.isfinite(x) and low_ok and x <= self.hi):
            unit = f" {self.unit}" if self.unit else ""
            bracket = "(" if self.lo_open else "["
            self.fail(f"{value} is outside {bracket}{self.lo:g}, {self.hi:g}]{unit}", param, ctx)
        return x


def skip_exit_collection() -> None:
    """At this process's exit, skip the interpreter's last garbage collections.

    A command ends with numpy, scipy (and for some pandas, matplotlib, distributed)
    loaded; the collections Python runs while it shuts down walk all of their objects:
    0.1-0.3 s of a command on the hour's log, 0.35-0.8 s of a batch. ``gc.freeze()``
    at exit puts them out of the collector's reach; the exit handlers still run and
    every file is closed as always (outputs are already renamed into place). Only for
    a process that ends with the command (the ``exolog`` program); registering it
    twice does nothing more.
    """
    atexit.unregister(gc.freeze)
    atexit.register(gc.freeze)


#: What the exolog program sets in its own environment before numpy loads, where the
#: variable is not set already: BLAS on one thread (OpenBLAS, which numpy's and
#: scipy's wheels ship; OpenMP builds; MKL), as Dask's nanny sets it for its workers,
#: and numpy's large arrays on ordinary pages (numpy's documented switch).
PROCESS_ENVIRONMENT = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1",
                       "MKL_NUM_THREADS": "1", "NUMPY_MADVISE_HUGEPAGE": "0"}


def process_environment_defaults() -> None:
    """Set :data:`PROCESS_ENVIRONMENT` where the environment does not say otherwise.

    * BLAS threads. OpenBLAS starts a thread per core as it loads, numpy's at
      ``import numpy`` and scipy's at ``import scipy.linalg``, and each spins for a
      while on a core. exolog gives BLAS only tall, thin matrices, where the threads
      gain nothing (the analyses that call it most hold it to one thread anyway), so
      on two cores the spinning took a core from the reader's and DIDIM's own
      threads: 0.2-0.5 s of CPU of a command on the hour's log.
    * Huge pages. numpy asks the kernel for 2 MB pages for every array of 4 MB or
      more. A command makes and frees such arrays by the hundred, each new one
      zeroed a whole 2 MB page at a time, and in a virtual machine a huge page is
      often memory the host has to hand back first: identify of the hour took 0.25 s
      longer for the same CPU time, report 0.3 s, identify of eight hours 8 s.
      exolog goes through its arrays once or twice in order, where ordinary pages
      cost nothing measurable.

    Both are read once, as numpy and its BLAS load, so this runs before numpy is
    imported (the command line imports it only for a command), and only for a
    process that ends with the command (the ``exolog`` program). Child processes (a
    batch's workers) inherit the settings.
    """
    if "numpy" in sys.modules:
        return  # loaded already with its settings: children would differ from this process
    for name, value in PROCESS_ENVIRONMENT.items():
        os.environ.setdefault(name, value)


class ExologGroup(click.Group):
    """The command group; a usage error is one line (``exolog: error: ...``), exit 2."""

    def main(self, args: Any = None, prog_name: str | None = None,
             complete_var: str | None = None, standalone_mode: bool = True,
             **extra: Any) -> Any:
        if standalone_mode:  # the process ends with the command (not a test's runner)
            skip_exit_collection()
            process_environment_defaults()
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except click.exceptions.UsageError as exc:
            cmd = exc.ctx.command_path if exc.ctx is not None else "exolog"
            click.echo(f"exolog: error: {_one_line(exc.format_message()).rstrip('.')}; see "
                       f"'{cmd} --help'", err=True)
            sys.exit(exc.exit_code)
        except click.ClickException as exc:
            click.echo(f"exolog: error: {_one_line(exc.format_message())}", err=True)
            sys.exit(exc.exit_code)
        except click.Abort:
            click.echo("exolog: aborted", err=True)
            sys.exit(1)
        if standalone_mode:
            sys.exit(rv if isinstance(rv, int) else 0)
        return rv


@click.group(cls=ExologGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="exolog")
def main() -> None:
    """Session logs of a hybrid elbow exoskeleton: inspect, re-simulate, simulate."""


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _outputs(*paths: Path | None, option: str = "-o") -> None:
    """Refuse (exit 2) before any work an output that is one of the command's inputs."""
    given = [p for p in paths if p is not None]
    refuse_inputs(given, option=option)
    for p in given:
        check_output_folder(p)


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
    from .io.mapping import parse_facts  # lazy: per command
    from .io import open_log  # lazy: per command

    session = open_log(log, mapping=mapping, facts=parse_facts(facts), strict=strict,
                       progress=_progress())
    _warn(session.warnings)
    return session


def _load_params(path: Path | None) -> Any:
    """The device physics of a parameters file, or None."""
    if path is None:
        return None
    from .dynamics.physics import load_device_params  # lazy: only with --params

    return load_device_params(path)


def _load_device(path: Path | None) -> Any:
    """The settings of a device file, or None."""
    if path is None:
        return None
    from .dynamics.device import load_device  # lazy: only with --device

    return load_device(path)


@main.command()
@LOG_ARG
@click.option("--json", "as_json", is_flag=True, help="Print a JSON document on stdout.")
@click.option("--strict", is_flag=True, help="Treat data-quality problems as errors (exit 5).")
@MAPPING_OPTS
@_handle_errors
def info(log: Path, as_json: bool, strict: bool, mapping: Path | None,
         facts: tuple[str, ...]) -> None:
    """Topics, rates, gaps, bad samples and session facts of LOG."""
    from .io import describe_log, format_info  # lazy: per command
    from .io.mapping import parse_facts  # lazy: per command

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
              help="Parameters file (TOML), for example from `exolog identify -o`.")
@click.option("--device", "device_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Device file (TOML): its motor limit, supply pressure and nominal gain.")
@click.option("--segment", "segment_s", default=0.5, show_default=True,
              type=Bounded(0.0, 86400.0, "s", lo_open=True),
              help="Open-loop horizon in seconds: restart from the measured state this often.")
@click.option("--settings", "settings_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Proposed settings of the closed loop's law (TOML: a [controller.NAME] "
                   "table, e.g. from `exolog plan --optimize`).")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON document on stdout.")
@click.option("--strict", is_flag=True, help="Treat data-quality problems as errors (exit 5).")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              help="Also write a copy of the session with the re-simulation as extra "
                   "channels (MCAP, for Foxglove's Plot panel).")
@MAPPING_OPTS
@_handle_errors
def resim(log: Path, controller: str, params_file: Path | None, device_file: Path | None,
          segment_s: float, settings_file: Path | None, as_json: bool, strict: bool,
          output: Path | None, mapping: Path | None, facts: tuple[str, ...]) -> None:
    """Re-simulate LOG open loop (recorded inputs) and closed loop (recorded reference)."""
    from .analysis.resim import format_resim, read_settings, resimulate  # lazy: per command

    _outputs(output)
    params, device = _load_params(params_file), _load_device(device_file)
    settings = None
    if settings_file is not None:
        if controller == "recorded":
            raise click.BadParameter("--settings needs --controller NAME (the law the "
                                     "settings are for)", param_hint="--settings")
        settings = read_settings(settings_file, controller)
    session = _open(log, mapping, facts, strict=strict)
    result = resimulate(session, params=params, device=device, controller=controller,
                        segment_s=segment_s, settings=settings)
    _warn(result.warnings)
    if output is not None:
        from .io.convert import write_resim_mcap  # lazy: only with -o
        from .io.mapping import parse_facts  # lazy: per command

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
@click.argument("scenario",
                type=click.Choice(["fig3", "lift", "excitation", "joystick", "drain", "axis",
                                   "pulley"]))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              required=True, help="The log to write (MCAP).")
@click.option("--seed", default=0, show_default=True, type=Bounded(0, 2**32 - 1, integer=True),
              help="Random seed.")
@click.option("--duration", "duration_s", type=Bounded(0.0, 86400.0, "s", lo_open=True),
              default=None,
              help="Length in seconds (scenarios with a repeating pattern).")
@click.option("--controller", type=click.Choice(["suboptimal-paper", "suboptimal", "pdg"]),
              default=None, help="Controller of the simulated device (default: the scenario's).")
@click.option("--compression", type=click.Choice(["zstd", "lz4", "none"]), default="zstd",
              show_default=True)
@click.option("--device", "device_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Device file of the simulated device (battery, tanks; default: the defaults).")
@click.option("--battery-soc", "battery_soc", type=Bounded(0.0, 1.0), default=1.0,
              show_default=True, help="The pack's state of charge at the start, 0..1.")
@click.option("--tank-bar", "tank_bar", type=Bounded(0.0, 400.0, "bar", lo_open=True),
              default=None, help="Tank pressure at the start (gauge); the tank then empties, "
                                 "no swaps (default: the device's full tanks, swapped).")
@click.option("--leak", "leak_NL_per_min", type=Bounded(0.0, 1000.0, "NL/min"), default=0.0,
              help="A leak upstream of the muscles, NL/min.")
@click.option("--to-cutoff", is_flag=True,
              help="Run the duty on past the log until the battery's cut-off: the truth "
                   "(--json) gets the time left.")
@click.option("--json", "as_json", is_flag=True, help="Print the simulation's truth as JSON.")
@_handle_errors
def simulate(scenario: str, output: Path, seed: int, duration_s: float | None,
             controller: str | None, compression: str, device_file: Path | None,
             battery_soc: float, tank_bar: float | None, leak_NL_per_min: float,
             to_cutoff: bool, as_json: bool) -> None:
    """Simulate SCENARIO on a device with realistic sensors and write a v1 log."""
    from .dynamics.device import DeviceSettings  # lazy: per command
    from .dynamics.scenarios import write_scenario  # lazy: per command

    sim = write_scenario(output, scenario, seed=seed, duration_s=duration_s,
                         controller=controller, compression=compression,
                         device=_load_device(device_file) or DeviceSettings(),
                         battery_soc_start=battery_soc, tank_start_bar=tank_bar,
                         leak_NL_per_min=leak_NL_per_min, to_cutoff=to_cutoff)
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
            x = float(value)
        except ValueError:
            raise click.BadParameter(f"'{value}' in '{item}' is not a number",
                                     param_hint="--fixed") from None
        if not math.isfinite(x):
            raise click.BadParameter(f"'{value}' in '{item}' is not a finite number",
                                     param_hint="--fixed")
        from .model.limits import MODEL  # lazy: only with --fixed

        rng = MODEL.get(name.strip())
        if rng is not None and not rng.holds(x):
            raise click.BadParameter(f"{item}: outside the physical range {rng}",
                                     param_hint="--fixed")
        out[name.strip()] = x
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
@click.option("--validate", "validate", type=Bounded(0.0, 0.9, lo_open=True), default=0.3,
              show_default=True,
              help="Fraction at the end of each log held out for validation.")
@click.option("--params", "params_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Parameters file with the known values to start from.")
@click.option("--device", "device_file", type=click.Path(dir_okay=False, path_type=Path),
              help="Device file (TOML) whose limits apply (motor torque, supply pressure).")
@click.option("--muscle-model", "muscle_model",
              type=click.Choice(["auto", "linear", "mckibben"]), default="auto",
              show_default=True,
              help="Muscle force model; auto fits both and keeps the one the data support.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              help="Write the identified device physics as a parameters file (TOML).")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON document on stdout.")
@MAPPING_OPTS
@_handle_errors
def identify(logs: tuple[Path, ...], free: str | None, fixed: tuple[str, ...], method: str,
             validate: float, params_file: Path | None, device_file: Path | None,
             muscle_model: str, output: Path | None,
             as_json: bool, mapping: Path | None, facts: tuple[str, ...]) -> None:
    """Identify inertia, friction, offset, muscle gains and force model from one or more LOGS."""
    from .analysis.identify import (  # lazy: per command
        format_identification, identify_logs, write_params)
    from .analysis.identify.data import SIGNALS_READ  # lazy: per command

    _outputs(output)
    if free is not None and not free.replace(",", "").strip():
        raise click.BadParameter(f"{free!r} names no parameter; give NAME,NAME,... or leave "
                                 "--free out to estimate all the data allow", param_hint="--free")
    params, device = _load_params(params_file), _load_device(device_file)
    # Each log keeps only what identification reads: 8 h of the rest is 200 MB a log.
    sessions = [_open(p, mapping, facts).keeping(SIGNALS_READ) for p in logs]
    free_names = [n.strip() for n in free.split(",") if n.strip()] if free else None
    result = identify_logs(sessions, free=free_names, fixed=_parse_fixed(fixed),
                           method=method, validate=validate, params=params,
                           progress=_progress(), muscle_model=muscle_model, device=device)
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
@click.argument("file", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print the settings as JSON on stdout.")
@_handle_errors
def device(file: Path | None, as_json: bool) -> None:
    """Print the default device file (TOML), a file to start from; or FILE's settings, checked."""
    from .dynamics.device import default_device_toml, load_device  # lazy: per command

    d = load_device(file)
    _warn(list(d.notes))
    if as_json:
        _emit_json({"device": d.to_dict(), "source": d.source})
    else:
        click.echo(default_device_toml(d), nl=False)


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
    from .analysis.energy.session import session_energy  # lazy: per command
    from .analysis.energy.text import format_energy  # lazy: per command

    params, device = _load_params(params_file), _load_device(device_file)
    session = _open(log, mapping, facts)
    report = session_energy(session, params=params, device=device)
    _warn(report.warnings)
    if as_json:
        _emit_json(report.to_dict())
    else:
        click.echo(format_energy(report))


@main.command()
@LOG_ARG
@DEVICE_OPT
@PARAMS_OPT
@click.option("--battery-Ah", "battery_Ah", type=Bounded(0.0, 1000.0, "A·h", lo_open=True),
              help="Battery capacity, A·h.")
@click.option("--tank-L", "tank_L", type=Bounded(0.0, 1000.0, "L", lo_open=True),
              help="Volume of one tank, L.")
@click.option("--tanks", "tanks", type=Bounded(1, 100, integer=True), help="Number of tanks.")
@click.option("--tank-bar", "tank_bar", type=Bounded(0.0, 300.0, "bar", lo_open=True),
              help="Tank gauge pressure at start, bar.")
@click.option("--min-supply-bar", "min_supply_bar", default="auto", show_default=True,
              help="Lowest usable supply pressure (gauge, bar), or 'auto'.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON document on stdout.")
@click.option("--follow", is_flag=True,
              help="LOG is still being written: read it again as it grows until it is "
                   "closed (or Ctrl-C); one updating line on a terminal, else a JSON "
                   "document a line per update.")
@click.option("--interval", "interval_s", type=Bounded(0.0, 3600.0, "s", lo_open=True),
              default=2.0, show_default=True, help="With --follow: seconds between readings.")
@MAPPING_OPTS
@_handle_errors
def autonomy(log: Path, device_file: Path | None, params_file: Path | None,
             battery_Ah: float | None,
             tank_L: float | None, tanks: int | None, tank_bar: float | None,
             min_supply_bar: str, as_json: bool, follow: bool, interval_s: float,
             mapping: Path | None, facts: tuple[str, ...]) -> None:
    """How long the battery and the air last at LOG's measured consumption."""
    from .analysis.autonomy import (  # lazy: per command
        device_with, format_autonomy, session_autonomy)
    from .dynamics.device import DeviceSettings  # lazy: per command

    if min_supply_bar != "auto":
        if not _is_number(min_supply_bar):
            raise click.BadParameter(f"{min_supply_bar!r} is not a number of bar nor 'auto'",
                                     param_hint="--min-supply-bar")
        try:
            min_supply: float | None = Bounded(0.0, 300.0, "bar").convert(
                min_supply_bar, None, None)
        except click.BadParameter as exc:
            exc.param_hint = "--min-supply-bar"
            raise
    else:
        min_supply = None
    params = _load_params(params_file)
    device = device_with(_load_device(device_file) or DeviceSettings(), battery_Ah=battery_Ah,
                         tank_L=tank_L, tanks=tanks, tank_bar=tank_bar)
    if follow:
        _follow(log, params, device, min_supply, interval_s, mapping, facts, as_json)
        return
    session = _open(log, mapping, facts)
    report = session_autonomy(session, params=params, device=device,
                              min_supply_bar=min_supply)
    _warn(report.warnings)
    if as_json:
        _emit_json(report.to_dict())
    else:
        click.echo(format_autonomy(report))


def _follow(log: Path, params: Any, device: Any, min_supply: float | None, interval_s: float,
            mapping: Path | None, facts: tuple[str, ...], as_json: bool) -> None:
    """``autonomy --follow``: one updating line on a terminal, else (or --json) JSON lines."""
    from .analysis.follow import Update, follow  # lazy: only with --follow
    from .io import open_log  # lazy: per command
    from .io.mapping import parse_facts  # lazy: per command

    tty = sys.stdout.isatty() and not as_json

    def emit(u: Update) -> None:
        if not tty:
            click.echo(json.dumps(json_safe(u.to_dict()), ensure_ascii=False))
            return
        q = u.operating_h
        sys.stdout.write(f"\r\033[K{u.log}: {u.duration_s:.0f} s logged; time left "
                         f"{_hours(q['p50'])} (P10 {_hours(q['p10'])}, P90 "
                         f"{_hours(q['p90'])}), limited by {u.limiting}"
                         f"{'; closed' if u.closed else ''}")
        sys.stdout.flush()

    def waiting(reason: str) -> None:
        if tty:
            sys.stdout.write(f"\r\033[K{log}: waiting for data ({_one_line(reason, 80)})")
            sys.stdout.flush()

    facts_d = parse_facts(facts)
    try:
        last = follow(log, emit, params=params, device=device, min_supply_bar=min_supply,
                      interval_s=interval_s, waiting=waiting,
                      read=lambda p: open_log(p, mapping=mapping, facts=facts_d))
    except KeyboardInterrupt:
        last = None
    if tty:
        sys.stdout.write("\n")
    if last is not None:
        _warn(last.warnings)


def _hours(x: float | None) -> str:
    if x is None or math.isnan(x):
        return "unknown"
    if math.isinf(x):
        return "unlimited"
    return f"{x:.2f} h" if x >= 0.1 else f"{x * 60:.1f} min"


@main.command()
@click.argument("task", type=click.Path(dir_okay=False, path_type=Path))
@PARAMS_OPT
@DEVICE_OPT
@click.option("--controller", default="suboptimal", show_default=True,
              type=click.Choice(["suboptimal-paper", "suboptimal", "pdg", "all"]))
@click.option("--samples", type=int, default=200,
              show_default=True,
              help="Parameter samples for the interval (with identified uncertainties).")
@click.option("--shift-h", "shift_h", type=Bounded(0.0, 1000.0, "h", lo_open=True),
              help="Size the battery (A·h) and the tanks to last this many hours at P10.")
@click.option("--from", "from_log", type=click.Path(dir_okay=False, path_type=Path),
              help="Start the task where this session's log ended: its charge, pack, "
                   "tank pressure and leak.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON document on stdout.")
@click.option("--optimize", is_flag=True,
              help="Also search the suboptimal law's settings for the longest operating time "
                   "(all controllers are planned).")
@click.option("--max-error-deg", "max_error_deg", type=float, default=None,
              help="With --optimize: the largest tracking RMS error allowed, degrees (the "
                   "largest error: 3 times it).  [default: 1.0]")
@MAPPING_OPTS
@_handle_errors
def plan(task: Path, params_file: Path | None, device_file: Path | None, controller: str,
         samples: int, shift_h: float | None, from_log: Path | None, as_json: bool,
         optimize: bool, max_error_deg: float | None, mapping: Path | None,
         facts: tuple[str, ...]) -> None:
    """Simulate a planned TASK (TOML) and project the operating time."""
    from .analysis.plan import MAX_SAMPLES, format_plan, load_task, run_plan  # lazy: per command

    if not 1 <= samples <= MAX_SAMPLES:
        raise click.BadParameter(f"must be from 1 to {MAX_SAMPLES}", param_hint="--samples")
    if max_error_deg is not None and not optimize:
        # a bound nothing would apply: the plan without a search has no constraint
        raise click.UsageError("--max-error-deg is the bound of --optimize's search; give "
                               "--optimize with it, or leave it out")
    if max_error_deg is not None and not (math.isfinite(max_error_deg)
                                          and 0.0 < max_error_deg <= 90.0):
        raise click.BadParameter(f"must be an angle in (0, 90] degrees, got {max_error_deg}",
                                 param_hint="--max-error-deg")
    params, device = _load_params(params_file), _load_device(device_file)
    the_task = load_task(task)
    if from_log is not None:
        from .analysis.planstate import start_from_log  # lazy: only with --from

        the_task = start_from_log(the_task, _open(from_log, mapping, facts), device, params)
    if optimize:
        from .analysis.optimize import (  # lazy: only with --optimize (scipy.optimize)
            DEFAULT_MAX_ERROR_DEG, format_optimized, optimize_plan)

        bound = DEFAULT_MAX_ERROR_DEG if max_error_deg is None else max_error_deg
        report, found = optimize_plan(the_task, params=params, device=device,
                                      max_error_deg=bound, samples=samples,
                                      progress=_progress("searching"))
        _warn(report.warnings)
        air = _air_model(report)
        if as_json:
            _emit_json({**report.to_dict(), "optimized": found.to_dict(),
                        "optimize": {**found.search_dict(), "air_model": air}})
        else:
            click.echo(format_plan(report))
            click.echo("")
        click.echo(format_optimized(found, air), err=as_json)
        return
    report = run_plan(the_task, params=params, device=device,
                      controller=controller, samples=samples, progress=_progress(),
                      shift_h=shift_h)
    _warn(report.warnings)
    if as_json:
        _emit_json(report.to_dict())
    else:
        click.echo(format_plan(report))


def _air_model(report: PlanReport) -> str:
    """The air model a plan assumed, in words (the device's volume growth)."""
    from .dynamics.device import DeviceSettings  # lazy: per command

    d = report.resolved.device or DeviceSettings()
    grow = d.muscle_volume_contracted_L / d.muscle_volume_L
    if abs(grow - 1.0) < 1e-9:
        return "air model: constant muscle volume"
    return (f"air model: muscle volume growing {grow:.2g}x from rest to "
            f"{100 * d.muscle_max_contraction:g} % contraction")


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
    from .io.mapping import parse_facts  # lazy: per command
    from .report.render import build_report  # lazy: per command

    fmts = tuple(dict.fromkeys(f.strip() for f in formats.split(",") if f.strip()))
    if not fmts or any(f not in REPORT_FORMATS for f in fmts):
        raise click.BadParameter(f"{formats!r}: give a comma-separated list of "
                                 f"{', '.join(REPORT_FORMATS)}", param_hint="--format")
    refuse_inputs([out_dir / f"report.{f}" for f in fmts])
    check_output_folder(out_dir / "report.json", missing_ok=True)
    params, device = _load_params(params_file), _load_device(device_file)
    task = None
    if task_file is not None:
        from .analysis.plan import load_task  # lazy: only with --task

        task = load_task(task_file)
    outcome = build_report(list(logs), out_dir, formats=fmts,
                           params=params, device=device,
                           task=task, progress=_progress(), mapping=mapping,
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
    from .io.convert import convert_log  # lazy: per command
    from .io.mapping import parse_facts  # lazy: per command

    _outputs(output)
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
    from .io.convert import export_log  # lazy: per command

    if output is None:
        output = _export_name(log, to)
    _outputs(output)
    session = _open(log, mapping, facts)
    res = export_log(session, output, to=to)
    click.echo(f"wrote {res.output}: {res.rows} rows, {len(res.columns)} columns")


def _export_name(log: Path, to: str) -> Path:
    """``LOG`` with the format's suffix, or ``LOG.exolog.<to>`` if that is an input."""
    plain = log.with_suffix(f".{to}")
    if plain != log and input_behind(plain) is None:
        return plain
    return log.with_name(f"{log.stem}.exolog.{to}")


@main.command()
@click.argument("inputs", nargs=-1, required=True)
@click.option("-o", "--output", "out_dir", type=click.Path(file_okay=False, path_type=Path),
              required=True, help="Folder for sessions.parquet, fleet.json and fleet.html.")
@click.option("--workers", type=click.IntRange(min=1), default=None,
              help="Local worker processes (default: the machine's cores; 1 runs in "
                   "this process).")
@click.option("--scheduler", default=None, metavar="ADDRESS",
              help="An existing Dask scheduler, e.g. tcp://10.0.0.5:8786.")
@click.option("--local", "local", type=click.Choice(LOCAL_BACKENDS),
              default=DEFAULT_LOCAL, show_default=True,
              help="How --workers N>1 run without --scheduler: Dask's multiprocessing "
                   "scheduler, or a distributed LocalCluster.")
@PARAMS_OPT
@DEVICE_OPT
@click.option("--force", is_flag=True, help="Analyse every session again, ignoring the "
                                            "existing table.")
@click.option("--level", type=Bounded(0.0, 1.0, lo_open=True), default=0.05, show_default=True,
              help="Significance level of the trends (Holm-corrected per device).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON on stdout.")
@_handle_errors
def batch(inputs: tuple[str, ...], out_dir: Path, workers: int | None, scheduler: str | None,
          local: str, params_file: Path | None, device_file: Path | None, force: bool, level: float,
          as_json: bool) -> None:
    """Analyse many session logs (files, folders, globs) into a fleet table and trends."""
    from .report.fleet import build_fleet  # lazy: per command

    outcome = build_fleet(list(inputs), out_dir, workers=workers, scheduler=scheduler,
                          params=_load_params(params_file), device=_load_device(device_file),
                          device_source=str(device_file) if device_file else None,
                          force=force, level=level, progress=_bar("analysing"), local=local)
    _warn(outcome.warnings)
    if as_json:
        _emit_json(outcome.to_dict())
    else:
        for path in outcome.files.values():
            click.echo(f"wrote {path}")
        click.echo(outcome.summary_line())
