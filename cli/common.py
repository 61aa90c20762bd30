"""What every command shares: turning library errors into one-line messages and exit codes.

Exit codes (stable, for pipelines):
  0  success
  1  an input or output problem (bad mesh, bad seams file, unwritable output, ...)
  2  the command line itself is wrong (click's usage errors)
  3  an internal error (a bug: please report it; SEAMCRAFT_DEBUG=1 shows the traceback)
  130  interrupted (Ctrl-C, SIGINT): the work in progress is stopped and not recorded
"""

from __future__ import annotations

import functools
import os
import sys

import click

from seamcrafter.errors import SeamcraftError

EXIT_OK = 0
EXIT_INPUT = 1
EXIT_USAGE = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for a command Ctrl-C ended


# --weld, for every command that loads meshes to cut or score them: load_mesh's weld_distance
weld_option = click.option(
    "--weld", default=0.0, show_default=True, type=click.FloatRange(0.0, 0.01), metavar="SHARE",
    help="Also weld vertices closer than this share of the bounding box's diagonal (1e-6: a polygon "
         "soup whose copies of a vertex differ by round-off); 0: only vertices at the same position.")


def fail(message: str, code: int = EXIT_INPUT):
    click.echo(f"error: {message}", err=True)
    sys.exit(code)


def interrupted():
    """Ctrl-C's one line and exit code (click's own would be a blank line, "Aborted!" and 1,
    the code of a bad input)."""
    click.echo("interrupted", err=True)
    sys.exit(EXIT_INTERRUPTED)


def handle_errors(fn):
    """Run a command body; SeamcraftError -> 'error: <path>: <problem>' and exit 1;
    KeyboardInterrupt -> 'interrupted' and exit 130."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except SeamcraftError as err:
            fail(str(err), EXIT_INPUT)
        except KeyboardInterrupt:
            interrupted()
        except (click.exceptions.Exit, click.ClickException, SystemExit):
            raise
        except MemoryError:
            fail("out of memory", EXIT_INPUT)
        except Exception as err:  # a bug: one line, not a traceback, unless asked
            if os.environ.get("SEAMCRAFT_DEBUG"):
                raise
            fail(f"internal error ({type(err).__name__}: {err}); set SEAMCRAFT_DEBUG=1 for details", EXIT_INTERNAL)

    return wrapper


class ProgressBar:
    """A rich progress bar on stderr, shown only once ``_start`` is called (so an error found
    before any work leaves nothing on stderr but its own line). Command reporters mix it in."""

    label = ""
    prog = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.prog is not None:
            return self.prog.__exit__(*exc)
        return None

    def _start(self, total, done: int = 0):
        from rich.console import Console

        console = Console(stderr=True)
        if not console.is_terminal:
            # a file or a pipe shows no bar, and rich would end it with an empty line there
            return
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.prog = Progress(TextColumn(self.label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                             TimeRemainingColumn(), TextColumn("{task.description}"), transient=True,
                             console=console)
        self.prog.__enter__()
        self.task = self.prog.add_task(f"({done} resumed)" if done else "", total=total or None)

    def _advance(self, description: str, n: int = 1):
        if self.prog is not None:
            self.prog.update(self.task, advance=n, description=description)
