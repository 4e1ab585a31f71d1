# Brooks across three hosts, locked: the layout of tests/integration/test_multihost.py in
# containers (docs/deployment.md). Usage, from the repository root:
#
#   docker compose -f docker/compose.yaml up --build      # dashboard: http://127.0.0.1:8080
#
# - credentials (one shot): `brooks credentials /creds` makes the stack's secrets (kept across
#   runs in the `creds` volume), and `brooks router-config` writes the router's config there:
#   its dictionary and the access-control rules of namespace brooks.
# - router: zenohd 1.10.2 (Dockerfile.zenohd) with that config, on tcp/router:7447.
# - host-a, host-b, host-c: one supervisor each (`brooks up --connect`), standing for three
#   machines: A the mapper and the dashboard, B the simulator, C the behaviours and the arbiter.
#   Each logs in with the shared credentials (on real machines: a copy of the folder). Every
#   host gives the same stack options, so each knows the whole table: B resumes a lock-step
#   simulator once every row on every host is up.
# tests/unit/test_compose.py checks this file with Brooks' own parsers; Docker cannot run on the
# development machines, so `up` itself has not been run there.

x-brooks: &brooks
  image: brooks:local
  build: { context: .., dockerfile: docker/Dockerfile }
  volumes: ["creds:/creds:ro"]
  networks: [bus]
  depends_on:
    router: { condition: service_started }
  restart: on-failure

services:
  credentials:
    image: brooks:local
    build: { context: .., dockerfile: docker/Dockerfile }
    entrypoint: ["sh", "-c"]
    command:
      - >-
        brooks credentials /creds &&
        brooks router-config --credentials /creds --listen tcp/0.0.0.0:7447
        > /creds/zenohd.json5
    volumes: ["creds:/creds"]
    network_mode: none
    restart: "no"

  router:
    image: brooks-zenohd:1.10.2
    build: { context: .., dockerfile: docker/Dockerfile.zenohd }
    command: ["-c", "/creds/zenohd.json5"]
    volumes: ["creds:/creds:ro"]
    networks: [bus]
    ports: ["7447:7447"]
    depends_on:
      credentials: { condition: service_completed_successfully }
    restart: on-failure

  host-a:
    <<: *brooks
    command:
      - up
      - --connect=tcp/router:7447
      - --credentials=/creds
      - --map=arena
      - --seed=1
      - --mode=realtime
      - --services=mapper,viewer
      - --host=a
      - --viewer-host=0.0.0.0
    ports: ["8080:8080"]

  host-b:
    <<: *brooks
    command:
      - up
      - --connect=tcp/router:7447
      - --credentials=/creds
      - --map=arena
      - --seed=1
      - --mode=realtime
      - --services=sim
      - --host=b

  host-c:
    <<: *brooks
    command:
      - up
      - --connect=tcp/router:7447
      - --credentials=/creds
      - --map=arena
      - --seed=1
      - --mode=realtime
      - --services=behaviours,arbiter
      - --host=c

networks:
  bus: {}

volumes:
  creds: {}
