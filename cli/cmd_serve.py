"""``graspgrid serve``: run the FastAPI controller (embedded local Ray of two workers, or join RAY_ADDRESS).

Settings come from ``GRASPGRID_*`` environment variables (see ``service/settings.py``);
the flags here override them. Without ``GRASPGRID_TOKEN`` it refuses to start unless
``--dev`` / ``GRASPGRID_DEV_MODE=1``.
"""

from __future__ import annotations

import argparse
import sys


def register(sub) -> None:
    p = sub.add_parser("serve", help="run the REST controller (FastAPI + Ray scheduler)")
    p.add_argument("--host", default=None, help="bind address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="port (default 8000)")
    p.add_argument("--store", default=None, help="results store: directory or pyarrow.fs URI (default ./results)")
    p.add_argument("--ledger", default=None, help="SQLite ledger path (default ./graspgrid-ledger.sqlite)")
    p.add_argument("--ray-address", default=None, help="join this Ray cluster (default: $RAY_ADDRESS, else embedded)")
    p.add_argument("--workers", type=int, default=None, help="CPUs of the embedded Ray (default 2)")
    p.add_argument("--dev", action="store_true", help="local development: allow running without a token")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pydantic import ValidationError

    from service.app import serve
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
    try:
        settings = Settings(**over)
    except ValidationError as e:
        msgs = "; ".join(err["msg"].removeprefix("Value error, ") for err in e.errors())
        print(f"graspgrid serve: refusing to start: {msgs}", file=sys.stderr)
        return 2
    serve(settings)
    return 0
