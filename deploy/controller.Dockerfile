# The graspgrid controller: FastAPI + the Ray scheduler (joins the cluster at RAY_ADDRESS).
# Build from the repository root:  docker build -f deploy/controller.Dockerfile -t graspgrid-controller:0.1.0 .
FROM python:3.11-slim
ENV PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /app
COPY pyproject.toml constraints.txt README.md ./
COPY graspgrid graspgrid
COPY cli cli
COPY scheduler scheduler
COPY service service
COPY workers workers
RUN pip install -c constraints.txt '.[service]' && useradd --create-home --uid 10001 graspgrid \
    && mkdir -p /data/results /data/ledger && chown -R graspgrid /data
USER graspgrid
EXPOSE 8000
HEALTHCHECK --interval=10s --timeout=5s --retries=6 \
  CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=4)"]
ENTRYPOINT ["graspgrid", "serve"]
CMD ["--host", "0.0.0.0", "--port", "8000"]
