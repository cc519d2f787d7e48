"""The ``graspgrid`` command line (the ``[service]`` extra: rich, ray, fastapi, ...).

:func:`main` is the console script's entry point. It imports the subcommands lazily so that an install of the
core alone (``pip install graspgrid``, no extras) gets a one-line error naming the extra to install, and exit 2,
instead of a ``ModuleNotFoundError`` traceback.
"""

from __future__ import annotations

import sys

# Top-level modules of the [service] extra that the subcommands import.
SERVICE_EXTRA_MODULES = frozenset(
    {"rich", "ray", "fastapi", "starlette", "uvicorn", "pydantic_settings", "multipart", "cachetools", "matplotlib", "PIL"}
)


def main(argv: list[str] | None = None) -> int:
    """Run ``graspgrid`` (``argv``: the arguments after the program name; default ``sys.argv[1:]``)."""
    try:
        from cli.main import main as run
    except ModuleNotFoundError as e:
        top = (e.name or "").split(".")[0]
        if top not in SERVICE_EXTRA_MODULES:
            raise
        print(
            f"graspgrid: error: the command line needs the [service] extra (module {top!r} is not installed): "
            "pip install 'graspgrid[service]'",
            file=sys.stderr,
        )
        return 2
    return run(argv)
