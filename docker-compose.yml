# The three programs as containers, plus a one-shot collector, on two private networks: the
# master on `ground`, the slave on `space`, the channel emulator on both. The arms have no route
# to each other: everything between them passes the relay (tested).
#
#   docker/build.sh                                  # once: build the teleop image
#   docker-compose run --rm report                   # run, collect, exit with the run's status
#   SCENARIO=mars docker-compose run --rm report     # another file of scenarios/
#   CLOCK=lockstep docker-compose run --rm report    # virtual time: the offline run, bit for bit
#
# Results land in ./runs/<scenario>/ (summary.json, trajectory.csv, plots/). The arms wait for
# the channel emulator's healthcheck, then for its start announcement (the programs' own
# coordinated start); nothing sleeps. Clean up with `docker-compose down`. Secure mode (TLS 1.3
# over QUIC, mutual authentication, access control): add `-f docker-compose.secure.yml` after
# `teleop certs certs` (see that file).
version: "2.4"

x-teleop: &teleop
  image: ${TELEOP_IMAGE:-teleop:local}
  # Only used when the image is missing: it stops with a message naming docker/build.sh.
  build:
    context: docker
    dockerfile: missing-image.Dockerfile
  volumes:
    - ./scenarios:/scenarios:ro
    - ${RUNS_DIR:-./runs}/${SCENARIO:-paper}:/out

services:
  channel-emulator:
    <<: *teleop
    command: ["channel-emulator", "--scenario", "/scenarios/${SCENARIO:-paper}.toml",
              "--session", "compose", "--listen", "tcp/0.0.0.0:7447", "--out", "/out", "--clock", "${CLOCK:-real}"]
    networks: [ground, space]
    healthcheck:
      test: ["CMD", "/usr/local/bin/teleop", "healthcheck", "--tcp", "127.0.0.1:7447"]
      interval: 1s
      timeout: 2s
      retries: 30

  slave:
    <<: *teleop
    networks: [space]
    command: ["slave", "--scenario", "/scenarios/${SCENARIO:-paper}.toml",
              "--session", "compose", "--connect", "tcp/channel-emulator:7447", "--out", "/out", "--clock", "${CLOCK:-real}"]
    depends_on:
      channel-emulator:
        condition: service_healthy

  master:
    <<: *teleop
    networks: [ground]
    command: ["master", "--scenario", "/scenarios/${SCENARIO:-paper}.toml",
              "--session", "compose", "--connect", "tcp/channel-emulator:7447", "--out", "/out", "--clock", "${CLOCK:-real}"]
    depends_on:
      channel-emulator:
        condition: service_healthy

  report:
    <<: *teleop
    networks: [ground]
    command: ["collect", "/out"]
    depends_on:
      master:
        condition: service_completed_successfully
      slave:
        condition: service_completed_successfully
      channel-emulator:
        condition: service_completed_successfully

networks:
  # The lab's side.
  ground:
    internal: true
  # The robot's side.
  space:
    internal: true
