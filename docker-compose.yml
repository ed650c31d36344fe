# A campaign on more than one machine: PostgreSQL as the store, a Ray head, N Ray workers and a coordinator.
#
#   docker compose up --build --scale ray-worker=3          # demo_sphere.toml on 3 workers
#   CAMPAIGN_FILE=nao_sim.toml docker compose up --scale ray-worker=8
#
# Every Ray service and the coordinator run the same image (Dockerfile: `pip install .`), so the code on the
# workers is the code on the coordinator and the code the tests run. The store is the only source of truth:
# the coordinator may be stopped and started again (`docker compose restart coordinator`) and resumes.
# Settings (environment or an .env file next to this one): CAMPAIGN_FILE, POSTGRES_PASSWORD, POSTGRES_PORT,
# RAY_HEAD_CPUS, RAY_DASHBOARD_PORT.

x-image: &image
  image: gait-campaign:latest
  build: .
  # Ray keeps its object store in /dev/shm; Docker's 64 MB default is too small for it.
  shm_size: "2gb"
  environment:
    # The Ray ports are reachable only inside this compose network (none is published but the dashboard's).
    RAY_AUTH_MODE: disabled
    RAY_USAGE_STATS_ENABLED: "0"

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: campaign
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-campaign}
      POSTGRES_DB: campaigns
    volumes:
      - pgdata:/var/lib/postgresql/data
    ports:
      # For the CLI on a laptop: --store postgresql+psycopg://campaign:PASSWORD@THIS_HOST:5432/campaigns
      - "${POSTGRES_PORT:-5432}:5432"
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U campaign -d campaigns"]
      interval: 5s
      timeout: 5s
      retries: 20
    restart: unless-stopped

  ray-head:
    <<: *image
    # No CPUs by default: the head schedules, the workers run trials (RAY_HEAD_CPUS=2 lets it run some too).
    command: >-
      ray start --head --port=6379 --num-cpus=${RAY_HEAD_CPUS:-0}
      --dashboard-host=0.0.0.0 --dashboard-port=8265 --disable-usage-stats --block
    ports:
      - "${RAY_DASHBOARD_PORT:-8265}:8265"
    healthcheck:
      test: ["CMD", "ray", "health-check", "--address", "127.0.0.1:6379"]
      interval: 5s
      timeout: 10s
      retries: 30
      start_period: 10s
    restart: unless-stopped

  ray-worker:
    <<: *image
    # One Ray node per container, all its CPUs used; scale with `--scale ray-worker=N`.
    command: ray start --address=ray-head:6379 --disable-usage-stats --block
    depends_on:
      ray-head:
        condition: service_healthy
    healthcheck:
      # The worker's node is registered with the head's GCS and the GCS answers.
      test: ["CMD", "ray", "health-check", "--address", "ray-head:6379"]
      interval: 10s
      timeout: 10s
      retries: 10
      start_period: 10s
    restart: unless-stopped

  coordinator:
    <<: *image
    # `campaign start` creates the campaign or resumes it; the same command after a crash or a restart.
    command: >-
      campaign start campaigns.d/${CAMPAIGN_FILE:-demo_sphere.toml}
      --store postgresql+psycopg://campaign:${POSTGRES_PASSWORD:-campaign}@postgres:5432/campaigns
      --ray-address ray-head:6379
      --executor ray
    volumes:
      # Campaign files are data: edit or add them without rebuilding the image.
      - ./campaigns.d:/app/campaigns.d:ro
    depends_on:
      postgres:
        condition: service_healthy
      ray-head:
        condition: service_healthy
      ray-worker:
        condition: service_healthy
    healthcheck:
      # The store answers and holds the schema this code needs (exit 4 if behind, 3 if unreachable).
      test:
        - CMD
        - campaign
        - status
        - --store
        - postgresql+psycopg://campaign:${POSTGRES_PASSWORD:-campaign}@postgres:5432/campaigns
      interval: 30s
      timeout: 20s
      retries: 3
      start_period: 30s
    # Exit 0: the campaign finished. A crash (or exit 5 while a dead predecessor's lease runs out) restarts
    # it, and `campaign start` resumes from the store.
    restart: on-failure

volumes:
  pgdata:
