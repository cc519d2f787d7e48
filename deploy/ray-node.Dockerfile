# A Ray node (head or worker) with graspgrid installed, so chunk tasks can import graspgrid and workers.
# Build from the repository root:  docker build -f deploy/ray-node.Dockerfile -t graspgrid-ray:0.1.0 .
FROM python:3.11-slim
ENV PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /app
COPY pyproject.toml constraints.txt README.md ./
COPY graspgrid graspgrid
COPY cli cli
COPY scheduler scheduler
COPY service service
COPY workers workers
RUN pip install -c constraints.txt '.[service]' && useradd --create-home --uid 10001 ray \
    && mkdir -p /data/results && chown -R ray /data
USER ray
# ray start arguments come from the command (head: --head --port=6379 ...; worker: --address=<head>:6379 ...)
ENTRYPOINT ["ray", "start", "--block"]
CMD ["--head", "--port=6379", "--include-dashboard=false", "--disable-usage-stats"]
