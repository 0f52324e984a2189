"""The `quadmrac` command. Bad input prints one line and exits 2.

The convention (docs/architecture.md, "Where a command's body lives"): this module only
declares each command's options, draws progress bars and echoes; the body (checks, work, and
the text printed) lives in the module of the command's idea: fly -> :mod:`quadmrac.fly`; info,
scenarios, controllers -> :mod:`quadmrac.info`; train -> :mod:`quadmrac.learning.training`;
reproduce -> :mod:`quadmrac.analysis.experiments`; campaign -> :mod:`quadmrac.campaign`.
A body raises ValueError for bad input; :func:`main` prints it as one line and exits 2."""

from __future__ import annotations

import signal
import sys

import click

from . import __version__, interrupts
from .profiles import DEFAULT_PROFILE, PROFILES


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
@click.option("--margins", is_flag=True, help="Gain and phase margins of the cascade's loops "
              "(linear models, docs/linear.md; needs python-control: pip install 'quadmrac[linear]').")
@click.option("--profile", type=click.Choice(PROFILES), default=None,
              help="The gains whose margins --margins prints (default tuned).")
def info(as_json: bool, model: str, margins: bool, profile: str | None) -> None:
    """Parameters, actuator limits, LQR gains and reference models; --margins: loop margins."""
    from .info import info_command

    click.echo(info_command(model, margins, profile, as_json))


@cli.command()
@click.option("--scenario", required=True, help="A shipped scenario name or a path to a TOML file.")
@click.option("--controller", required=True, help="Controller stack (see `quadmrac controllers`).")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output folder.")
@click.option("--duration", type=float, default=None, help="Override the flight duration [s].")
@click.option("--seed", type=int, default=None, help="Override the scenario's seed.")
@click.option("--no-figures", is_flag=True, help="Skip the figures (faster).")
@click.option("--weights", type=click.Path(), default=None,
              help="Folder of trained networks for the nnmrac-* stacks (default: shipped).")
@click.option("--profile", type=click.Choice(PROFILES), default=DEFAULT_PROFILE,
              show_default=True,
              help="paper: the laws and numbers as printed; tuned: the same architecture "
                   "designed to track (docs/paper-map.md).")
@click.option("--robust", default=None, metavar="KEY=VALUE,...",
              help="Robust modification of the adaptive laws, over the scenario's [robust] "
                   "table: position=projection,attitude=sigma,position_sigma=0.01 (modes: none, "
                   "deadzone, sigma, emod, projection; docs/robust.md).")
def fly(scenario, controller, out, duration, seed, no_figures, weights, profile, robust) -> None:
    """Fly one scenario with one controller; write metrics.json, flight.csv and figures."""
    from .fly import fly as run, summary

    m = run(scenario, controller, out, duration=duration, seed=seed, figures=not no_figures,
            weights=weights, profile=profile, robust=robust)
    click.echo(summary(m))
    click.echo(f"  wrote {out}/metrics.json, {out}/flight.csv" + ("" if no_figures else f", {out}/figures/"))


@cli.command()
@click.option("--out", type=click.Path(file_okay=False), default="trained-weights",
              show_default=True, help="Folder for the networks (.npz + .json) and figures.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--no-figures", is_flag=True)
@click.option("--profile", type=click.Choice(PROFILES), default="paper",
              show_default=True, help="Which loop the networks are trained for (the tuned "
              "profile's networks: docs/neural-tuned.md).")
def train(out, seed, no_figures, profile) -> None:
    """Regenerate every network: FFNN-MRAC position and the RNN-STR attitude networks."""
    from tqdm import tqdm

    from .learning.training import check_train_inputs, train_all, train_steps, train_text

    check_train_inputs(out, seed)
    with tqdm(total=train_steps(profile), desc="training", unit="step") as bar:
        summary = train_all(out, seed=seed, progress=bar.update, figures=not no_figures,
                            profile=profile)
    click.echo(train_text(summary, out))


@cli.command()
@click.option("--out", type=click.Path(file_okay=False), default="results", show_default=True)
@click.option("--quick", is_flag=True, help="Shortened flights (8 s each), a smoke check.")
@click.option("--jobs", type=int, default=None, help="Worker processes (default: all cores).")
@click.option("--weights", type=click.Path(), default=None,
              help="Folder of trained networks (default: shipped).")
@click.option("--robust", default=None, metavar="KEY=VALUE,...",
              help="Robust modification of every flight's adaptive laws instead of the "
                   "profiles' defaults, as fly --robust (docs/robust.md).")
def reproduce(out, quick, jobs, weights, robust) -> None:
    """The paper's experiments: 5 scenarios x the four stacks in both profiles (paper, tuned)
    + the se3 reference -> metrics, figures, claims per profile, report."""
    from tqdm import tqdm

    from .analysis.experiments import check_reproduce_inputs, reproduce as run, reproduce_flights, \
        reproduce_text

    from .fly import named_option

    robust = check_reproduce_inputs(out, jobs, weights, robust,  # --jobs, --robust and --out
                                    weights_errors=lambda: named_option("--weights"))  # name themselves
    cmd = "quadmrac " + " ".join(sys.argv[1:]) if sys.argv[1:] else "quadmrac reproduce"
    with tqdm(total=reproduce_flights(), desc="flights", unit="flight") as bar:
        res = run(out, quick=quick, jobs=jobs, weights=weights, progress=bar.update, command=cmd,
                  robust=robust, more_sections=[_quick_bench(jobs)])
    click.echo(reproduce_text(res, out))


@cli.command()
@click.argument("spec", type=click.Path(dir_okay=False))
@click.option("--out", required=True, type=click.Path(file_okay=False),
              help="Campaign folder (a rerun resumes it).")
@click.option("--workers", type=int, default=None, help="Local worker processes (default: all cores).")
@click.option("--scheduler", default=None, help="An existing Dask scheduler, tcp://HOST:PORT.")
@click.option("--batch-size", type=int, default=None, help="Flights per Dask task (default: up to 32).")
@click.option("--only", default=None, metavar="CONTROLLER:INDEX",
              help="Re-fly one flight alone into DIR/reflown/.")
def campaign(spec, out, workers, scheduler, batch_size, only) -> None:
    """Many flights with varied values on Dask -> DIR/flights.parquet, summary.html (docs/campaign.md)."""
    if only is None:
        from .campaign.engine import prestart

        prestart(workers, scheduler)  # the workers' server imports while the spec is read
    from .campaign.cli import main as run

    run(spec, out, workers, scheduler, batch_size, only, "quadmrac " + " ".join(sys.argv[1:]))


@cli.command()
@click.argument("suite")
@click.option("--out", required=True, type=click.Path(file_okay=False),
              help="Bench folder (a rerun resumes it).")
@click.option("--stacks", default=None, metavar="A,B,...", help="Stacks to fly instead of the suite's.")
@click.option("--seeds", type=int, default=None, help="Paired seeds per condition instead of the suite's.")
@click.option("--trajectories", default=None, metavar="A,B,...",
              help="Scenarios (names or .toml paths) instead of the suite's trajectories.")
@click.option("--workers", type=int, default=None, help="Local worker processes (default: all cores).")
@click.option("--scheduler", default=None, help="An existing Dask scheduler, tcp://HOST:PORT.")
@click.option("--batch-size", type=int, default=None, help="Flights per Dask task (default: up to 32).")
@click.option("--profile", type=click.Choice(["paper", "tuned"]), default=None,
              help="The stacks' profile instead of the suite's (default tuned).")
def bench(suite, out, stacks, seeds, trajectories, workers, scheduler, batch_size, profile) -> None:
    """A suite (robust, quick or a .toml) of conditions x stacks x paired seeds on Dask ->
    DIR/flights.parquet, bench.json, bench.html (docs/bench.md)."""
    from .campaign.engine import prestart

    prestart(workers, scheduler)  # the workers' server imports while the suite is read
    from .campaign.bench import main as run

    run(suite, out, stacks, seeds, trajectories, workers, scheduler, batch_size, profile,
        "quadmrac " + " ".join(sys.argv[1:]))


def _quick_bench(jobs):
    """The quick bench suite (issue 17) as a report section, flown into the staged output."""
    def section(folder):
        from .campaign.bench import report_section

        return report_section(folder / "bench-quick", workers=jobs)
    return section


@cli.command()
def scenarios() -> None:
    """List the shipped scenarios."""
    from .info import scenarios_text

    click.echo(scenarios_text())


@cli.command()
def controllers() -> None:
    """List the controller stacks of each profile."""
    from .info import controllers_text

    click.echo(controllers_text())


_SIGNAL = {"last": signal.SIGINT}  # the signal that interrupted the command


def _interrupt(signum, frame) -> None:
    """SIGTERM (and SIGINT) as Ctrl-C: a KeyboardInterrupt, so that every ``finally`` and
    ``except BaseException`` runs (staging folders removed, worker processes ended); recorded
    too (:mod:`quadmrac.interrupts`), for a raise Python ignores (in a GC callback)."""
    _SIGNAL["last"] = signum
    interrupts.record(signum)
    raise KeyboardInterrupt


def interrupt_exit_code() -> int:
    """128 + the signal that interrupted the command: 130 after Ctrl-C (SIGINT), 143 after
    SIGTERM (the shells' convention)."""
    return 128 + int(_SIGNAL["last"])


def _interrupted() -> None:
    name = signal.Signals(_SIGNAL["last"]).name
    click.echo(f"quadmrac: interrupted by {name}", err=True)
    sys.exit(interrupt_exit_code())


def _os_error(exc: OSError) -> str:
    what = exc.strerror or type(exc).__name__
    where = f"'{exc.filename}'" if exc.filename is not None else ""
    if getattr(exc, "filename2", None) is not None:
        where += f" -> '{exc.filename2}'"
    return f"{where}: {what}" if where else (str(exc).splitlines()[0] if str(exc) else what)


def main(argv=None) -> None:
    """Run the command: bad input, OSError and MemoryError print one line and exit 2;
    SIGINT / SIGTERM print one line and exit 130 / 143 (:func:`interrupt_exit_code`)."""
    import threading

    handlers = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            handlers[sig] = signal.signal(sig, _interrupt)
    _SIGNAL["last"] = signal.SIGINT
    interrupts.clear()
    try:
        _run(argv)
    finally:
        for sig, h in handlers.items():
            signal.signal(sig, h)


def _run(argv) -> None:
    try:
        cli.main(args=argv, prog_name="quadmrac", standalone_mode=False)
        interrupts.check()  # an interrupt whose KeyboardInterrupt Python ignored
    except KeyboardInterrupt:
        _interrupted()
    except click.exceptions.Abort as exc:
        if isinstance(exc.__context__, KeyboardInterrupt):  # click turns ^C into Abort
            _interrupted()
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
    except OSError as exc:  # a file-system refusal: no space, read-only, too long, ...
        _fail(_os_error(exc))
    except MemoryError:
        _fail("out of memory (a size the budget does not cover; QUADMRAC_MAX_FLIGHT_BYTES "
              "bounds the flight's arrays)")


if __name__ == "__main__":
    main()
