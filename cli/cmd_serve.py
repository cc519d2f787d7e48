"""``graspgrid serve``: run the FastAPI controller (embedded local Ray of two workers, or join RAY_ADDRESS).

Settings come from ``GRASPGRID_*`` environment variables (see ``service/settings.py``);
the flags here override them. Without ``GRASPGRID_TOKEN`` it refuses to start unless
``--dev`` / ``GRASPGRID_DEV_MODE=1``. The ledger is ``--ledger``, else ``GRASPGRID_LEDGER``,
else — on a local store — the store directory's ``<store>/ledger.sqlite``, the ledger
``graspgrid run`` and ``evaluate`` use by default (:func:`cli.common.default_ledger`); only
a remote store (``s3://...``) falls back to the settings' own default.
"""

from __future__ import annotations

import argparse
import sys

from .common import DEFAULT_STORE, LEDGER_NAME, add_ledger_arg, default_ledger
from .progress import add_quiet_arg


def register(sub) -> None:
    p = sub.add_parser("serve", help="run the REST controller (FastAPI + Ray scheduler)")
    p.add_argument("--host", default=None, help="bind address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="port (default 8000)")
    p.add_argument(
        "--store",
        default=None,
        metavar="DIR|URI",
        help=f"results store: a directory or a pyarrow.fs URI (default $GRASPGRID_STORE, else ./{DEFAULT_STORE})",
    )
    add_ledger_arg(
        p, help=f"SQLite job ledger (default $GRASPGRID_LEDGER, else <store>/{LEDGER_NAME} for a local store, as run and evaluate use)"
    )
    p.add_argument("--ray-address", default=None, help="join this Ray cluster (default: $RAY_ADDRESS, else embedded)")
    p.add_argument("--workers", type=int, default=None, help="CPUs of the embedded Ray (default 2)")
    p.add_argument("--dev", action="store_true", help="local development: allow running without a token")
    add_quiet_arg(p, help="accepted by every command; the controller's log is not affected (no-op)")
    p.set_defaults(func=run)


def settings_from_args(args: argparse.Namespace):
    """The controller's Settings: the flags over ``GRASPGRID_*``; the ledger defaults to ``<store>/ledger.sqlite``
    when neither ``--ledger`` nor ``GRASPGRID_LEDGER`` names one and the store is local. Raises pydantic's
    ValidationError for bad settings."""
    from service.settings import Settings

    over = {
        k: v
        for k, v in {
            "host": args.host,
            "port": args.port,
            "store": args.store,
            "ledger": args.ledger,
            "ray_address": args.ray_address,
            "local_workers": args.workers,
            "dev_mode": True if args.dev else None,
        }.items()
        if v is not None
    }
    settings = Settings(**over)
    if "ledger" not in settings.model_fields_set:  # neither --ledger nor GRASPGRID_LEDGER
        path = default_ledger(settings.store)
        if path is not None:
            settings.ledger = str(path)
    return settings


def run(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from service.app import serve

    try:
        settings = settings_from_args(args)
    except ValidationError as e:
        msgs = "; ".join(err["msg"].removeprefix("Value error, ") for err in e.errors())
        print(f"graspgrid serve: refusing to start: {msgs}", file=sys.stderr)
        return 2
    serve(settings)
    return 0
