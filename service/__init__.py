"""The FastAPI controller: REST API under /v1 over the scheduler and the results store."""
