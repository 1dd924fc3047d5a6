# One image for every service; compose picks the process with `command`.
# Multi-arch: python:3.11-slim exists for amd64 (laptop) and arm64 (Jetson).
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
# libgl/libglib: opencv-headless and pybullet's TinyRenderer need none beyond these.
RUN apt-get update \
 && apt-get install -y --no-install-recommends libglib2.0-0 libgomp1 \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /app
# Dependencies first (pinned in pyproject.toml) so code edits do not reinstall them.
COPY pyproject.toml README.md ./
RUN mkdir -p shared services hexapod && touch shared/__init__.py services/__init__.py hexapod/__init__.py \
 && pip install . && pip uninstall -y hexapod-stack
COPY shared ./shared
COPY services ./services
COPY hexapod ./hexapod
COPY config ./config
COPY scenarios ./scenarios
RUN pip install --no-deps .

# Services are peers of the host's zenoh router (compose: the `zenoh` service).
ENV ZENOH_CONFIG=/app/docker/zenoh/peer.json5
COPY docker/zenoh ./docker/zenoh
ENTRYPOINT ["python", "-m"]
CMD ["hexapod", "--help"]
