# PostgreSQL, two API replicas (each `serve --workers 2`), one refit worker:
#   cp docker/valve-health.env.example docker/valve-health.env   # then set the keys and password
#   docker compose -f docker/compose.yaml up -d --build
# See docs/operations.md.
name: valve-health

services:
  db:
    image: postgres:16
    env_file: valve-health.env          # POSTGRES_PASSWORD
    environment:
      POSTGRES_USER: valve_health
      POSTGRES_DB: valve_health
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "valve_health", "-d", "valve_health"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  migrate:                              # once, before any API process or worker starts
    image: valve-health:latest
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["migrate"]
    env_file: valve-health.env          # VALVE_HEALTH_DATABASE_URL
    depends_on:
      db:
        condition: service_healthy
    restart: "no"

  api:
    image: valve-health:latest
    command: ["serve", "--workers", "2", "--no-worker"]
    env_file: valve-health.env          # VALVE_HEALTH_DATABASE_URL, VALVE_HEALTH_API_KEYS
    environment:
      VALVE_HEALTH_HOST: 0.0.0.0
      VALVE_HEALTH_PORT: "8000"
      VALVE_HEALTH_LOG_FORMAT: json
    ports:
      - "8000-8001:8000"
    deploy:
      replicas: 2
    depends_on:
      migrate:
        condition: service_completed_successfully
    healthcheck:                        # alive, then ready (database, schema, surrogates, worker)
      test: ["CMD", "valve-health", "probe", "/healthz", "/readyz"]
      interval: 10s
      timeout: 6s
      start_period: 60s
      retries: 3
    restart: unless-stopped

  worker:
    image: valve-health:latest
    command: ["worker"]
    env_file: valve-health.env          # VALVE_HEALTH_DATABASE_URL
    environment:
      VALVE_HEALTH_LOG_FORMAT: json
      VALVE_HEALTH_RAW_RETENTION_DAYS: "30"
    deploy:
      replicas: 1
    depends_on:
      migrate:
        condition: service_completed_successfully
    restart: unless-stopped

volumes:
  pgdata:
