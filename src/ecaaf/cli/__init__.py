"""The ``ecaaf`` command. Each sub-command lives in its own module and registers itself here.

Every user error (:class:`ecaaf.errors.EcaafError`, a bad option) and every ``OSError``,
``MemoryError`` and ``RecursionError`` ends as one line on stderr and exit code 2; SIGINT
(Ctrl-C) and SIGTERM end as one line and exit code 130 and 143 (128 + the signal). Nothing
half-written is left behind because all outputs are written atomically.
"""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from ecaaf import __version__
from ecaaf.config.resources import MEMORY_CAP_ENV
from ecaaf.errors import EcaafError, Interrupted, acknowledge_stop, stop_signals

app = typer.Typer(
    name="ecaaf",
    help="Edge Computing Assisted Autonomous Flight: city, radio map, case study, campaign.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"ecaaf {__version__}")
        raise typer.Exit()


@app.callback()
def _options(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_print_version, is_eager=True, help="Print the version and exit."),
    ] = False,
    verbose: Annotated[
        int, typer.Option("--verbose", "-v", count=True, help="More log lines on stderr (-v: debug).")
    ] = 0,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="Warnings and errors only on stderr.")] = False,
    max_memory_gib: Annotated[
        float | None,
        typer.Option(
            "--max-memory-gib",
            envvar=MEMORY_CAP_ENV,
            min=0.001,
            help="Refuse a run whose grids would need more memory, GiB (default: this machine's RAM).",
        ),
    ] = None,
) -> None:
    """Progress and notices go to stderr as log lines; results go to stdout and files."""
    from ecaaf.config.resources import set_memory_cap_gib
    from ecaaf.logs import configure

    configure(-1 if quiet else verbose)
    set_memory_cap_gib(max_memory_gib)


_registered: list[bool] = []


def _register() -> None:
    if _registered:
        return
    _registered.append(True)
    from ecaaf.cli import campaign_cmd, case_study_cmd, city_cmd, config_cmd, radiomap_cmd, sweep_cmd

    app.add_typer(config_cmd.app, name="config")
    app.command("case-study")(case_study_cmd.case_study)
    app.command("city")(city_cmd.city)
    app.command("campaign")(campaign_cmd.campaign)
    app.command("radiomap")(radiomap_cmd.radiomap)
    app.command("sweep")(sweep_cmd.sweep)


def _os_error_text(err: OSError) -> str:
    what = err.strerror or type(err).__name__
    if err.filename is not None:
        return f"{err.filename}: {what}"
    return f"{what}: {err}" if str(err) and str(err) != what else what


def main(argv: list[str] | None = None) -> int:
    _register()
    with stop_signals():
        try:
            return _run(argv)
        except Interrupted as stop:  # a second stop signal while the first one was reported
            acknowledge_stop()
            return stop.exit_code


def _run(argv: list[str] | None) -> int:
    try:
        rv = app(args=argv, standalone_mode=False)
    except Interrupted as stop:
        acknowledge_stop()
        print(f"error: {stop}", file=sys.stderr)
        return stop.exit_code
    except KeyboardInterrupt:  # raised by code that bypassed the stop-signal handler
        print("error: interrupted by SIGINT", file=sys.stderr)
        return 130
    except EcaafError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except typer.Exit as ex:
        return int(ex.exit_code)
    except typer.Abort:
        print("error: aborted", file=sys.stderr)
        return 130
    except typer.TyperException as err:  # typer vendors click: usage errors derive from this
        message = err.format_message() if hasattr(err, "format_message") else str(err)
        if message:  # empty for "no arguments: help was shown"
            print(f"error: {message}", file=sys.stderr)
        return 2
    except MemoryError:
        print(
            "error: out of memory; the scenario's grids are too fine for this machine "
            "(coarser area.cell_m or radiomap steps, or fewer --workers)",
            file=sys.stderr,
        )
        return 2
    except RecursionError:
        print("error: input nested too deeply to read (RecursionError)", file=sys.stderr)
        return 2
    except OSError as err:
        print(f"error: {_os_error_text(err)}", file=sys.stderr)
        return 2
    if rv == 130:  # typer's answer to a KeyboardInterrupt it caught itself
        print("error: interrupted by SIGINT", file=sys.stderr)
        return 130
    return rv if isinstance(rv, int) else 0


if __name__ == "__main__":
    sys.exit(main())
