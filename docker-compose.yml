# bodycast in containers. README "Deploy on two hosts" has the commands; in short:
#   images, once per host:   bash docker/build-images.sh   (no registry: the base is built locally)
#   one host, first try:     docker compose up             (.env: COMPOSE_PROFILES=sender,receiver,web)
#   sender host:             COMPOSE_PROFILES=sender docker compose -p bodycast-sender up
#   receiver host:           COMPOSE_PROFILES=receiver BODYCAST_HOST_STREAMER=<sender address> docker compose -p bodycast-receiver up
#   both as two hosts on one machine, checked end to end: bash tests/e2e/run.sh
# Profiles: sender, receiver, web (the WebXR page), tap (Prometheus), taps (Foxglove, Rerun),
# replay (an MCAP recording instead of the sensor), record (topics into the data volume), pose,
# vmc (the received stream out to a VMC app), vmc-receive (a VMC performer in the camera's place).
# Works with docker-compose 1.29 and the Compose v2 plugin (tried: 1.29.2, 2.26.1): only keys
# both accept. Every service: config from BODYCAST_* env (the names the services read:
# `bodycast config NAME`), `bodycast health NAME` as healthcheck, a non-root user (10001), a
# read-only root filesystem, state only in the data volume at /data (sensor frame cache, numba JIT
# and Mesa caches in /data/cache, recordings in /data/recordings, the received video
# /data/received.mp4). The volume is the project's named volume `data`; BODYCAST_DATA=/abs/path
# mounts a host folder instead (owned by uid 10001).

x-service: &service
  volumes: ["${BODYCAST_DATA:-data}:/data"]
  read_only: true
  tmpfs: ["/tmp"]
  stop_grace_period: 10s
  restart: unless-stopped

x-env: &env
  BODYCAST_BIND: 0.0.0.0
  BODYCAST_HOST_SENSOR: sensor
  BODYCAST_HOST_SEGMENTER: segmenter
  BODYCAST_HOST_RIGGER: rigger
  BODYCAST_HOST_STREAMER: ${BODYCAST_HOST_STREAMER:-streamer}
  BODYCAST_LOG_LEVEL: ${BODYCAST_LOG_LEVEL:-info}
  BODYCAST_SENSOR_CACHE_DIR: /data/cache/sensor

# health endpoints bind to loopback inside each container: the check asks 127.0.0.1, not the
# service name the other services use (BODYCAST_HOST_<NAME>)
services:
  sensor:
    <<: *service
    image: bodycast-sensor:latest
    build: {context: ., target: sensor}
    profiles: ["sender"]
    environment:
      <<: *env
      BODYCAST_SENSOR_SOURCE: ${BODYCAST_SENSOR_SOURCE:-synthetic}
      BODYCAST_SENSOR_INPUT: ${BODYCAST_SENSOR_INPUT:-}
      BODYCAST_SENSOR_SESSION: ${BODYCAST_SENSOR_SESSION:-default}
      BODYCAST_SENSOR_GAIT: ${BODYCAST_SENSOR_GAIT:-procedural}
      BODYCAST_SENSOR_BODIES: ${BODYCAST_SENSOR_BODIES:-true}   # false with the pose profile: pose publishes them
      BODYCAST_SENSOR_DEVICE: ${BODYCAST_SENSOR_DEVICE:-}       # a live camera's serial or index (k4a, realsense)
      BODYCAST_SENSOR_COLOR_JPEG: "true"   # 1080p colour as JPEG on the compose network (raw bgr8 is 186 MB/s)
      BODYCAST_SENSOR_LOOP: "true"         # synthetic: first pass renders (and caches), later passes replay at exact 30 Hz
    command: ["sensor"]
    healthcheck: {test: ["CMD", "env", "BODYCAST_HOST_SENSOR=127.0.0.1", "bodycast", "health", "sensor"], interval: 5s, timeout: 5s, retries: 3, start_period: 30s}

  segmenter:
    <<: *service
    image: bodycast-core:latest
    build: {context: ., target: core}
    profiles: ["sender", "replay"]
    environment: *env
    command: ["segmenter"]
    # best effort (it drops a backlog, scans need 2 frames): on a shared small machine the viewer's
    # software rendering gets the CPU first (2 cores: ~12 instead of ~2.5 distinct renders per second)
    cpu_shares: 256
    healthcheck: {test: ["CMD", "env", "BODYCAST_HOST_SEGMENTER=127.0.0.1", "bodycast", "health", "segmenter"], interval: 5s, timeout: 5s, retries: 3, start_period: 30s}

  rigger:
    <<: *service
    image: bodycast-rigger:latest
    build: {context: ., target: rigger}
    profiles: ["sender", "replay"]
    environment: *env
    command: ["rigger"]
    healthcheck: {test: ["CMD", "env", "BODYCAST_HOST_RIGGER=127.0.0.1", "bodycast", "health", "rigger"], interval: 5s, timeout: 5s, retries: 3, start_period: 30s}

  streamer:
    <<: *service
    image: bodycast-core:latest
    build: {context: ., target: core}
    profiles: ["sender", "replay", "vmc-receive"]
    environment:
      <<: *env
      BODYCAST_STREAMER_CURVE_SECRET: ${BODYCAST_STREAMER_CURVE_SECRET:-}   # a .key_secret file in /data, or the Z85 secret
      BODYCAST_STREAMER_CURVE_ALLOW: ${BODYCAST_STREAMER_CURVE_ALLOW:-}     # a folder of receivers' .key files, or Z85 keys
    command: ["streamer"]
    # net.scan, net.skeleton and its second TCP path: what the receiver host reaches
    ports: ["5631:5631", "5632:5632", "5682:5682"]
    healthcheck: {test: ["CMD", "env", "BODYCAST_HOST_STREAMER=127.0.0.1", "bodycast", "health", "streamer"], interval: 5s, timeout: 5s, retries: 3, start_period: 30s}

  viewer:
    <<: *service
    image: bodycast-viewer:latest
    build: {context: ., target: viewer}
    profiles: ["receiver"]
    environment:
      <<: *env
      BODYCAST_VIEWER_CURVE_SECRET: ${BODYCAST_VIEWER_CURVE_SECRET:-}   # its own .key_secret file or Z85 secret
      BODYCAST_VIEWER_CURVE_SERVER: ${BODYCAST_VIEWER_CURVE_SERVER:-}   # the streamer's public key (file or Z85)
      BODYCAST_VIEWER_WAIT_S: ${BODYCAST_VIEWER_WAIT_S:-300}   # the sender needs a front and a back view, then builds the model
      BODYCAST_VIEWER_DURATION: ${BODYCAST_VIEWER_DURATION:-30}
      BODYCAST_VIEWER_CAMERA: ${BODYCAST_VIEWER_CAMERA:-auto}
      BODYCAST_VIEWER_HUD: ${BODYCAST_VIEWER_HUD:-true}
      BODYCAST_VIEWER_OUTPUT: /data/received.mp4
      BODYCAST_VIEWER_GAMEPAD: "off"
    command: ["viewer"]
    restart: "no"
    cpu_shares: 2048
    # the docker host itself, for a sender whose ports are published on this machine
    # (tests/e2e/run.sh: BODYCAST_HOST_STREAMER=host.docker.internal)
    extra_hosts: ["host.docker.internal:host-gateway"]
    healthcheck: {test: ["CMD", "env", "BODYCAST_HOST_VIEWER=127.0.0.1", "bodycast", "health", "viewer"], interval: 5s, timeout: 5s, retries: 3, start_period: 30s}

  # The WebXR page (services/viewer/README.md, "Web page and VR"): a second viewer on the receiver
  # host with no window, serving the page and its poses on port 8090, published on the receiver
  # host's loopback (a headset reaches it by `adb reverse tcp:8090 tcp:8090`); on the LAN:
  # BODYCAST_WEB_PUBLISH=0.0.0.0 BODYCAST_VIEWER_WEB_TLS=true BODYCAST_VIEWER_WEB_TOKEN=<secret>
  # BODYCAST_VIEWER_WEB_NAMES=<receiver's LAN address> (the self-signed certificate's names).
  viewer-web:
    <<: *service
    image: bodycast-viewer:latest
    build: {context: ., target: viewer}
    profiles: ["web"]
    environment:
      <<: *env
      BODYCAST_VIEWER_CURVE_SECRET: ${BODYCAST_VIEWER_CURVE_SECRET:-}
      BODYCAST_VIEWER_CURVE_SERVER: ${BODYCAST_VIEWER_CURVE_SERVER:-}
      BODYCAST_VIEWER_WEB: "8090"
      BODYCAST_VIEWER_WEB_BIND: 0.0.0.0   # inside the container; what leaves the host is the ports line
      BODYCAST_VIEWER_WEB_TOKEN: ${BODYCAST_VIEWER_WEB_TOKEN:-}
      BODYCAST_VIEWER_WEB_TLS: ${BODYCAST_VIEWER_WEB_TLS:-false}
      BODYCAST_VIEWER_WEB_TLS_DIR: /data/keys/web-tls
      BODYCAST_VIEWER_WEB_NAMES: ${BODYCAST_VIEWER_WEB_NAMES:-}
      BODYCAST_VIEWER_GAMEPAD: "off"
    command: ["viewer"]
    ports: ["${BODYCAST_WEB_PUBLISH:-127.0.0.1}:${BODYCAST_WEB_PORT:-8090}:8090"]
    extra_hosts: ["host.docker.internal:host-gateway"]
    healthcheck: {test: ["CMD", "env", "BODYCAST_HOST_VIEWER=127.0.0.1", "bodycast", "health", "viewer"], interval: 5s, timeout: 5s, retries: 3, start_period: 30s}

  # Bandwidth per topic for Prometheus (bodycast_bytes_total{topic=...} and friends) at
  # http://<host>:9109/metrics, on the sender host (it taps the sender's topics) or a receiver
  # host (BODYCAST_HOST_STREAMER=<sender address>: net.scan, net.skeleton only).
  tap:
    <<: *service
    image: bodycast-core:latest
    build: {context: ., target: core}
    profiles: ["tap"]
    environment:
      <<: *env
      BODYCAST_TAP_CURVE_SECRET: ${BODYCAST_TAP_CURVE_SECRET:-}   # the tap's key pair when the streamer uses CURVE
      BODYCAST_TAP_CURVE_SERVER: ${BODYCAST_TAP_CURVE_SERVER:-}   # the streamer's public key
    command: ["tap", "--prometheus", "9109", "--addr", "0.0.0.0", "--topics", "${BODYCAST_TAP_TOPICS:-net.scan net.skeleton}"]
    ports: ["${BODYCAST_TAP_PUBLISH:-127.0.0.1}:${BODYCAST_TAP_PORT:-9109}:9109"]
    extra_hosts: ["host.docker.internal:host-gateway"]
    healthcheck: {test: ["CMD", "env", "BODYCAST_HOST_TAP=127.0.0.1", "bodycast", "health", "tap"], interval: 5s, timeout: 5s, retries: 3, start_period: 30s}

  # Look at the running sender in Foxglove / Rerun (beside the other services; attach and detach
  # at will: the pipeline never waits for a tap). Foxglove app: open ws://<docker host>:8765 with
  # docs/foxglove-layout.json. Rerun viewer: rerun --connect rerun+http://<docker host>:9876/proxy
  # (the same stream is also written to /data/tap.rrd).
  tap-foxglove:
    <<: *service
    image: bodycast-taps:latest
    build: {context: ., target: taps}
    profiles: ["taps"]
    environment: *env
    command: ["tap", "--foxglove", "8765", "--addr", "0.0.0.0"]
    ports: ["8765:8765"]
    healthcheck: {test: ["CMD", "env", "BODYCAST_HOST_TAP=127.0.0.1", "bodycast", "health", "tap"], interval: 5s, timeout: 5s, retries: 3, start_period: 30s}

  tap-rerun:
    <<: *service
    image: bodycast-taps:latest
    build: {context: ., target: taps}
    profiles: ["taps"]
    environment: *env
    command: ["tap", "--rerun", "--rerun-port", "9876", "--rerun-save", "/data/tap.rrd", "--addr", "0.0.0.0"]
    ports: ["9876:9876"]
    healthcheck: {test: ["CMD", "env", "BODYCAST_HOST_TAP=127.0.0.1", "bodycast", "health", "tap"], interval: 5s, timeout: 5s, retries: 3, start_period: 30s}

  # An MCAP recording from the data volume instead of the sensor (`bodycast replay`): with the
  # replay profile the segmenter, rigger and streamer start without the sensor, and the replay
  # answers at the sensor's name. COMPOSE_PROFILES=replay,receiver BODYCAST_REPLAY_FILE=/data/recordings/x.mcap
  replay:
    <<: *service
    image: bodycast-core:latest
    build: {context: ., target: core}
    profiles: ["replay"]
    environment: *env
    networks: {default: {aliases: [sensor]}}
    command: ["replay", "${BODYCAST_REPLAY_FILE:-/data/recordings/session.mcap}", "--rate", "${BODYCAST_REPLAY_RATE:-1}",
              "--loop", "${BODYCAST_REPLAY_LOOP:-true}", "--settle", "3"]
    restart: "no"
    healthcheck: {test: ["CMD", "env", "BODYCAST_HOST_REPLAY=127.0.0.1", "bodycast", "health", "replay"], interval: 5s, timeout: 5s, retries: 3, start_period: 30s}

  # Chosen topics into the data volume until stopped (`bodycast record`; a chunk is flushed every
  # second, and each start writes a new file named by its start time).
  # COMPOSE_PROFILES=record BODYCAST_RECORD_TOPICS="sensor.color sensor.depth ..." docker compose up record
  record:
    <<: *service
    image: bodycast-core:latest
    build: {context: ., target: core}
    profiles: ["record"]
    environment:
      <<: *env
      BODYCAST_RECORD_CURVE_SECRET: ${BODYCAST_RECORD_CURVE_SECRET:-}   # for net.* topics of a CURVE streamer
      BODYCAST_RECORD_CURVE_SERVER: ${BODYCAST_RECORD_CURVE_SERVER:-}
    command: ["record", "-o", "/data/recordings/session-%Y%m%d-%H%M%S.mcap", "--topics",
              "${BODYCAST_RECORD_TOPICS:-sensor.calibration sensor.color sensor.depth sensor.body_index sensor.bodies}"]
    healthcheck: {test: ["CMD", "env", "BODYCAST_HOST_RECORD=127.0.0.1", "bodycast", "health", "record"], interval: 5s, timeout: 5s, retries: 3, start_period: 30s}

  # The skeleton from colour and depth alone (cameras without body tracking, or the synthetic
  # sensor without its own): BODYCAST_SENSOR_BODIES=false COMPOSE_PROFILES=sender,receiver,pose
  # It stands in for the sensor on sensor.bodies / sensor.body_index (same ports: the registry's
  # stand_in), so it shares the sensor container's network namespace; its image holds the
  # device-and-pose environment (requirements-device.txt, numpy < 2, mediapipe).
  pose:
    <<: *service
    image: bodycast-device:latest
    build: {context: ., target: device}
    profiles: ["pose"]
    network_mode: "service:sensor"
    depends_on: [sensor]
    environment:
      <<: *env
      BODYCAST_POSE_WIDTH_PX: ${BODYCAST_POSE_WIDTH_PX:-480}
    command: ["pose"]
    healthcheck: {test: ["CMD", "env", "BODYCAST_HOST_POSE=127.0.0.1", "bodycast", "health", "pose"], interval: 5s, timeout: 5s, retries: 3, start_period: 30s}

  # VMC out (services/vmc/README.md), on a receiver host: the received stream (net.skeleton, net.scan)
  # as VMC over UDP to a VSeeFace / Unity EVMC4U / Warudo on the docker host (its port 39539):
  # COMPOSE_PROFILES=receiver,vmc BODYCAST_HOST_STREAMER=<sender address>; elsewhere
  # BODYCAST_VMC_SEND=<host>:<port>.
  vmc-send:
    <<: *service
    image: bodycast-core:latest
    build: {context: ., target: core}
    profiles: ["vmc"]
    environment:
      <<: *env
      BODYCAST_VMC_SEND: ${BODYCAST_VMC_SEND:-host.docker.internal:39539}
      BODYCAST_VMC_ORIGIN_M: ${BODYCAST_VMC_ORIGIN_M:-0,-1.0,2.5}
      BODYCAST_VMC_BONE_POSITIONS: ${BODYCAST_VMC_BONE_POSITIONS:-rest}
      BODYCAST_VMC_CURVE_SECRET: ${BODYCAST_VMC_CURVE_SECRET:-}   # its own key pair when the streamer uses CURVE
      BODYCAST_VMC_CURVE_SERVER: ${BODYCAST_VMC_CURVE_SERVER:-}   # the streamer's public key
    command: ["vmc"]
    extra_hosts: ["host.docker.internal:host-gateway"]
    healthcheck: {test: ["CMD", "env", "BODYCAST_HOST_VMC=127.0.0.1", "bodycast", "health", "vmc"], interval: 5s, timeout: 5s, retries: 3, start_period: 30s}

  # VMC in: a VMC performer (a phone or VR tracking app) publishes sensor.bodies in the camera's
  # place (it answers at the sensor's name, as replay does), and the streamer sends them on:
  # COMPOSE_PROFILES=vmc-receive; the performer sends to UDP port 39539 of this host
  # (BODYCAST_VMC_PUBLISH=0.0.0.0 for a phone on the LAN).
  vmc-receive:
    <<: *service
    image: bodycast-core:latest
    build: {context: ., target: core}
    profiles: ["vmc-receive"]
    networks: {default: {aliases: [sensor]}}
    environment:
      <<: *env
      BODYCAST_VMC_RECEIVE: "39539"
      BODYCAST_VMC_RECEIVE_BIND: 0.0.0.0   # inside the container; what leaves the host is the ports line
      BODYCAST_VMC_ORIGIN_M: ${BODYCAST_VMC_ORIGIN_M:-0,-1.0,2.5}
      BODYCAST_VMC_SKELETON: ${BODYCAST_VMC_SKELETON:-model}
    command: ["vmc"]
    ports: ["${BODYCAST_VMC_PUBLISH:-127.0.0.1}:${BODYCAST_VMC_PORT:-39539}:39539/udp"]
    healthcheck: {test: ["CMD", "env", "BODYCAST_HOST_VMC=127.0.0.1", "bodycast", "health", "vmc"], interval: 5s, timeout: 5s, retries: 3, start_period: 30s}

volumes:
  data: {}
