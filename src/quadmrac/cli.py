"""The `quadmrac` command. Bad input prints one line and exits 2."""

from __future__ import annotations

import json
import sys

import click

from . import __version__


class UsageError(ValueError):
    """A user-facing input error: printed as one line, exit code 2."""


def _fail(message: str) -> None:
    click.echo(f"quadmrac: error: {message}", err=True)
    sys.exit(2)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="quadmrac")
def cli() -> None:
    """Fly the paper's quadrotor with NN-MRAC, MRAC and LQR; reproduce its experiments."""


@cli.command()
@click.option("--json", "as_json", is_flag=True, help="Print machine-readable JSON.")
@click.option("--model", default="paper", show_default=True, help="Plant model: paper or rigid_body.")
def info(as_json: bool, model: str) -> None:
    """Parameters, actuator limits, LQR gains and reference models."""
    from .info import info_dict, info_text
    from .params import QuadrotorParams

    d = info_dict(QuadrotorParams(model=model))
    click.echo(json.dumps(d, indent=2) if as_json else info_text(d))


@cli.command()
@click.option("--scenario", required=True, help="A shipped scenario name or a path to a TOML file.")
@click.option("--controller", required=True, help="Controller stack (see `quadmrac controllers`).")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output folder.")
@click.option("--duration", type=float, default=None, help="Override the flight duration [s].")
@click.option("--seed", type=int, default=None, help="Override the scenario's seed.")
@click.option("--no-figures", is_flag=True, help="Skip the figures (faster).")
def fly(scenario, controller, out, duration, seed, no_figures) -> None:
    """Fly one scenario with one controller; write metrics.json, flight.csv and figures."""
    from .fly import fly as run, summary

    m = run(scenario, controller, out, duration=duration, seed=seed, figures=not no_figures)
    click.echo(summary(m))
    click.echo(f"  wrote {out}/metrics.json, {out}/flight.csv" + ("" if no_figures else f", {out}/figures/"))


@cli.command()
def scenarios() -> None:
    """List the shipped scenarios."""
    from .scenario import load_scenario, scenario_names

    for name in scenario_names():
        sc = load_scenario(name)
        click.echo(f"{name:<22} {sc.duration:7.1f} s  {sc.description}")


@cli.command()
def controllers() -> None:
    """List the controller stacks."""
    from .control.stack import STACKS

    for name, info in STACKS.items():
        click.echo(f"{name:<16} {info.description}")


def main(argv=None) -> None:
    try:
        cli.main(args=argv, prog_name="quadmrac", standalone_mode=False)
    except click.exceptions.Abort:
        _fail("aborted")
    except click.exceptions.NoArgsIsHelpError as exc:  # bare `quadmrac`: help, not an error
        click.echo(exc.ctx.get_help() if exc.ctx else exc.format_message())
        sys.exit(0)
    except click.exceptions.ClickException as exc:
        _fail(exc.format_message())
    except ValueError as exc:  # our validation errors: one line, exit 2
        _fail(str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
    except FileNotFoundError as exc:
        _fail(f"file not found: {exc.filename}")


if __name__ == "__main__":
    main()
