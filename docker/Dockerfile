# One image with liptrack installed; each service is an entry point:
#   docker run --rm -it liptrack liptrack sim --connect tcp/router:7447
FROM python:3.11-slim-bookworm

ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 \
    MUJOCO_GL=disable LIPTRACK_CACHE=/home/liptrack/.cache/liptrack

RUN groupadd --system liptrack && useradd --system --gid liptrack --create-home --home-dir /home/liptrack liptrack

WORKDIR /opt/liptrack
COPY pyproject.toml README.md ./
COPY liptrack ./liptrack
COPY controller ./controller
COPY simrobot ./simrobot
COPY dashboard ./dashboard
COPY config ./config
RUN pip install --no-cache-dir . && mkdir -p /sessions && chown liptrack:liptrack /sessions

USER liptrack
WORKDIR /home/liptrack
# the sessions folder is a volume (see compose.yaml); the dashboard port is 8080
VOLUME ["/sessions"]
EXPOSE 8080 7447
ENTRYPOINT ["liptrack"]
CMD ["--help"]
