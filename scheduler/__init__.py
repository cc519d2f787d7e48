"""Job planning, dispatch to Ray, and the durable job ledger (see :mod:`scheduler.ledger`)."""
