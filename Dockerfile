# bodycast's container images: one Dockerfile, one image per kind of service, each holding only
# what its services import (requirements/*.txt). They share their lower layers (the base, the
# core packages), so the disk holds those once:
#   core    segmenter, streamer, relay, record, replay, the Prometheus tap   (requirements/core.txt)
#   sensor  core + numba, the demo person                                   (+ requirements/sensor.txt)
#   rigger  core + Mesa's libGL/libEGL (open3d links them), open3d, trimesh (+ requirements/rigger.txt)
#   viewer  core + Mesa, VTK/pyvista, the web page's server and three.js    (+ requirements/viewer.txt)
#   taps    core + Foxglove and Rerun                                       (+ requirements/taps.txt)
#   device  the camera SDKs and the pose model (numpy < 2, requirements-device.txt): pose
# Build one: docker build --target viewer -t bodycast-viewer:latest .  (docker/build-images.sh: all)
# Base: docker/base-image.sh (a debootstrapped Debian 12, built locally: no registry is reachable).
# Layers go from slow-and-stable to fast-changing: a code change rebuilds only the last copy.
# The stages are in build order: the legacy builder (docker-compose 1.29) builds every stage
# before the target, so the rarely wanted device image comes last.

FROM bodycast-base:bookworm-r2 AS user
ENV PIP_CERT=/etc/ssl/certs/ca-certificates.crt PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_CACHE_DIR=1 \
    PYTHONUNBUFFERED=1 PYTHONDONTWRITEBYTECODE=1 PYTHONPATH=/app PATH=/opt/venv/bin:$PATH \
    BODYCAST_BIND=0.0.0.0 BODYCAST_SENSOR_CACHE_DIR=/data/cache/sensor NUMBA_CACHE_DIR=/data/cache/numba \
    XDG_CACHE_HOME=/data/cache/xdg XDG_CONFIG_HOME=/tmp/config HOME=/tmp
# the services run as bodycast (10001), never root; /data (the data volume) is theirs, so a new
# named volume mounted there starts owned by them
RUN groupadd --gid 10001 bodycast && useradd --uid 10001 --gid 10001 --no-create-home --home-dir /tmp \
      --shell /usr/sbin/nologin bodycast && mkdir -p /data && chown 10001:10001 /data \
    && printf '#!/bin/sh\nexec python3 -m bodycast.cli "$@"\n' >/usr/local/bin/bodycast && chmod 755 /usr/local/bin/bodycast
WORKDIR /data
ENTRYPOINT ["bodycast"]
CMD ["--help"]

FROM user AS deps-core
COPY requirements/core.txt /app/requirements/core.txt
RUN python3 -m venv /opt/venv && pip install -q -r /app/requirements/core.txt

# the code, compiled here so that no service writes into /app (root filesystems are read-only)
FROM deps-core AS code
COPY pyproject.toml /app/
COPY schemas /app/schemas
COPY bodycast /app/bodycast
COPY services /app/services
COPY benchmarks /app/benchmarks
RUN python3 -m compileall -q /app && bodycast --help >/dev/null

FROM deps-core AS core
COPY --from=code /app /app
USER 10001:10001

FROM deps-core AS deps-sensor
COPY requirements/sensor.txt /app/requirements/sensor.txt
RUN pip install -q -r /app/requirements/sensor.txt
COPY scripts/fetch-person.sh /app/scripts/fetch-person.sh
RUN cd /app && PYTHON=python3 bash scripts/fetch-person.sh /app/.assets/makehuman

FROM deps-sensor AS sensor
COPY --from=code /app /app
USER 10001:10001

# libGL / libEGL and Mesa behind them: open3d links them, the viewer renders through them (llvmpipe)
FROM deps-core AS deps-gl
RUN apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends libgl1 libegl1 \
    && rm -rf /var/lib/apt/lists/*

FROM deps-gl AS deps-rigger
COPY requirements/rigger.txt /app/requirements/rigger.txt
RUN pip install -q -r /app/requirements/rigger.txt

FROM deps-rigger AS rigger
COPY --from=code /app /app
USER 10001:10001

FROM deps-gl AS deps-viewer
# libjs-three: three.js for the viewer's web page (served from /usr/share/javascript/three)
RUN apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends libjs-three \
    && rm -rf /var/lib/apt/lists/*
COPY requirements/viewer.txt /app/requirements/viewer.txt
RUN pip install -q -r /app/requirements/viewer.txt
# render offscreen through EGL (Mesa llvmpipe) straight away instead of trying an X display first
ENV VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow

FROM deps-viewer AS viewer
COPY --from=code /app /app
USER 10001:10001

FROM deps-core AS deps-taps
COPY requirements/taps.txt /app/requirements/taps.txt
RUN pip install -q -r /app/requirements/taps.txt

FROM deps-taps AS taps
COPY --from=code /app /app
USER 10001:10001

# the device-and-pose environment on its own venv (numpy < 2: the camera SDKs and mediapipe are
# built against numpy 1.x), everything pinned in requirements-device.txt and installed --no-deps
FROM user AS deps-device
RUN apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends libgl1 libegl1 \
    && rm -rf /var/lib/apt/lists/*
COPY requirements-device.txt /app/requirements-device.txt
RUN python3 -m venv /opt/venv && pip install -q --no-deps -r /app/requirements-device.txt

FROM deps-device AS device
COPY --from=code /app /app
USER 10001:10001
