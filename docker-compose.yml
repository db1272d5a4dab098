# A coordinator and workers rendering the demo scene into ./out:
#   deploy/build-image.sh            # or: docker build -f deploy/Dockerfile --target full -t sweep:local .
#   SWEEP_TOKEN=$(openssl rand -hex 16) docker compose up --scale worker=4 --exit-code-from coordinator
# (docker-compose v1: the same with `docker-compose`)
# SWEEP_TOKEN is required: the coordinator listens on 0.0.0.0 and refuses a
# missing, short (< 16 characters) or placeholder token ("change-me"). Set
# SWEEP_OPERATOR_TOKEN too (another random value) to allow
# `coordinator status --action hold|release|cancel`; without it those are refused.
# The coordinator exits 0 once every frame is final; workers exit 0 when told so.
# Flags: SCENE, FRAMES, RESOLUTION, INTEGRATOR, ITERATIONS, SPP, SEED (see docs/distributed.md).
services:
  coordinator:
    image: ${SWEEP_IMAGE:-sweep:local}
    command:
      - coordinator
      - serve
      - /scenes/${SCENE:-cornell-caustics/cornell-caustics.gltf}
      - --out
      - /out
      - --listen
      - 0.0.0.0:7878
      - --frames
      - ${FRAMES:-0..4}
      - --resolution
      - ${RESOLUTION:-64x64}
      - --integrator
      - ${INTEGRATOR:-pmcer-time}
      - --iterations
      - ${ITERATIONS:-2}
      - --seed
      - ${SEED:-0}
      - --linger-ms
      - "5000"
    environment:
      SWEEP_TOKEN: ${SWEEP_TOKEN:?set SWEEP_TOKEN to a random token of 16 or more characters (openssl rand -hex 16)}
      SWEEP_OPERATOR_TOKEN: ${SWEEP_OPERATOR_TOKEN:-}
    volumes:
      - ${OUT:-./out}:/out
    healthcheck:
      test: ["CMD", "coordinator", "status", "--host", "http://127.0.0.1:7878", "--once"]
      interval: 1s
      timeout: 5s
      retries: 60
      # Margin for a slow start on a loaded host (the coordinator answers
      # during PMC-ER's preprocess): failures in this period do not count,
      # and the first success marks it healthy at once.
      start_period: 15m
  worker:
    image: ${SWEEP_IMAGE:-sweep:local}
    command: ["worker", "join", "--host", "http://coordinator:7878", "--give-up-after", "60"]
    environment:
      SWEEP_TOKEN: ${SWEEP_TOKEN:?set SWEEP_TOKEN to a random token of 16 or more characters (openssl rand -hex 16)}
    depends_on:
      coordinator:
        condition: service_healthy
