# bodycast on two hosts. Build once per host:   bash docker/base-image.sh && docker build -t bodycast:latest .
#   sender host:    docker-compose --profile sender up
#   receiver host:  BODYCAST_SENDER_HOST=<sender address> docker-compose --profile receiver up
#   one host (demo): docker-compose --profile sender --profile receiver up
# Every service: config from BODYCAST_* env, `bodycast health NAME` as healthcheck, state only in
# ./out (recordings, videos) mounted at /data.
version: "3.8"

x-service: &service
  image: bodycast:latest
  build: .
  volumes: ["./out:/data"]
  stop_grace_period: 10s
  restart: unless-stopped

x-env: &env
  BODYCAST_BIND: 0.0.0.0
  BODYCAST_HOST_SENSOR: sensor
  BODYCAST_HOST_SEGMENTER: segmenter
  BODYCAST_HOST_RIGGER: rigger
  BODYCAST_HOST_STREAMER: ${BODYCAST_SENDER_HOST:-streamer}
  BODYCAST_LOG_LEVEL: ${BODYCAST_LOG_LEVEL:-info}

services:
  sensor:
    <<: *service
    profiles: ["sender"]
    environment:
      <<: *env
      BODYCAST_SOURCE: ${BODYCAST_SOURCE:-synthetic}
      BODYCAST_INPUT: ${BODYCAST_INPUT:-}
      BODYCAST_LOOP: "true"
    command: ["sensor"]
    healthcheck: {test: ["CMD", "bodycast", "health", "sensor"], interval: 10s, timeout: 5s, retries: 3}

  segmenter:
    <<: *service
    profiles: ["sender"]
    environment: *env
    command: ["segmenter"]
    healthcheck: {test: ["CMD", "bodycast", "health", "segmenter"], interval: 10s, timeout: 5s, retries: 3}

  rigger:
    <<: *service
    profiles: ["sender"]
    environment: *env
    command: ["rigger"]
    healthcheck: {test: ["CMD", "bodycast", "health", "rigger"], interval: 10s, timeout: 5s, retries: 3}

  streamer:
    <<: *service
    profiles: ["sender"]
    environment:
      <<: *env
      BODYCAST_CURVE_SECRET: ${BODYCAST_STREAMER_SECRET:-}   # e.g. /data/keys/streamer.key_secret
      BODYCAST_CURVE_ALLOW: ${BODYCAST_CURVE_ALLOW:-}         # e.g. /data/keys/receivers/
    command: ["streamer"]
    # net.scan, net.skeleton and its second TCP path: what the receiver host reaches
    ports: ["5631:5631", "5632:5632", "5682:5682"]
    healthcheck: {test: ["CMD", "bodycast", "health", "streamer"], interval: 10s, timeout: 5s, retries: 3}

  viewer:
    <<: *service
    profiles: ["receiver"]
    environment:
      <<: *env
      BODYCAST_CURVE_SECRET: ${BODYCAST_VIEWER_SECRET:-}     # e.g. /data/keys/viewer.key_secret
      BODYCAST_CURVE_SERVER: ${BODYCAST_CURVE_SERVER:-}      # e.g. /data/keys/streamer.key
    command: ["viewer", "--output", "/data/received.mp4", "--duration", "${BODYCAST_VIEWER_SECONDS:-30}"]
    restart: "no"
    healthcheck: {test: ["CMD", "bodycast", "health", "viewer"], interval: 10s, timeout: 5s, retries: 3}
