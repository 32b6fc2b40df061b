"""mirrorkit's command line (Click); :func:`main` is the console script (``mirrorkit = mirrorkit.cli:main``).

Light on purpose: the console script imports this package, and :func:`main` takes SIGINT before
anything heavy loads.
"""


def main() -> None:
    """The ``mirrorkit`` console script: :func:`mirrorkit.cli.main.main`, with a Ctrl-C that comes
    before a command handles its own signals (while click and the command line load, the first
    0.1-0.3 s of every command, or while click parses) ending the program at once, exit 130 and one
    line instead of a traceback: nothing has been written then. A command installs its own handler
    (:func:`mirrorkit.core.signals.stop_on_signals`, which cleans up) and puts this one back when done."""
    # _signal, signal's core: signal itself imports enum, 10-30 ms in which a Ctrl-C is a traceback.
    import _signal  # type: ignore[import-not-found]
    import os  # loaded with the interpreter

    def interrupted(signum: int, frame: object) -> None:
        os.write(2, b"mirrorkit: error: interrupted by SIGINT; no partial output is left\n")
        os._exit(130)

    if _signal.getsignal(_signal.SIGINT) is _signal.default_int_handler:  # not ignored (nohup, &)
        _signal.signal(_signal.SIGINT, interrupted)
    from .main import main as run

    run()
