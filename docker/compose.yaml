# Brooks across several hosts: a zenohd router and each service in its own container, every one
# connecting explicitly to tcp/router:7447 (multicast does not cross Docker bridges).
# Usage (from the repository root): docker compose -f docker/compose.yaml up --build
# Across real machines, run the router on one host and give every service
# `--connect tcp/<router-host>:7447`.
x-brooks: &brooks
  build: { context: .., dockerfile: docker/Dockerfile }
  depends_on: [router]
  restart: on-failure

services:
  router:
    build: { context: .., dockerfile: docker/Dockerfile.zenohd }
    ports: ["7447:7447"]
  sim:
    <<: *brooks
    command: ["sim", "--map", "arena", "--connect", "tcp/router:7447"]
  avoid:
    <<: *brooks
    command: ["behaviour", "avoid", "--connect", "tcp/router:7447"]
  follow:
    <<: *brooks
    command: ["behaviour", "follow", "--connect", "tcp/router:7447"]
  wander:
    <<: *brooks
    command: ["behaviour", "wander", "--connect", "tcp/router:7447"]
  arbiter:
    <<: *brooks
    command: ["arbiter", "--connect", "tcp/router:7447"]
  mapper:
    <<: *brooks
    command: ["mapper", "--connect", "tcp/router:7447"]
  viewer:
    <<: *brooks
    command: ["viewer", "--host", "0.0.0.0", "--connect", "tcp/router:7447"]
    ports: ["8080:8080"]
