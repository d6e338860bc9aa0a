# Secure mode on top of docker-compose.yml: Zenoh over QUIC (TLS 1.3) with mutual
# authentication, and access control by certificate identity (see net/src/secure.rs).
#
#   docker/build.sh                                                         # the image
#   cargo run --release -p teleop -- certs certs                            # ./certs/
#   docker-compose -f docker-compose.yml -f docker-compose.secure.yml run --rm report
#
# Each program mounts the folder read-only and presents its own certificate (its common name is
# its service name). CERTS_DIR names another folder.
version: "2.4"

services:
  channel-emulator:
    command: ["channel-emulator", "--scenario", "/scenarios/${SCENARIO:-paper}.toml",
              "--session", "compose", "--listen", "quic/0.0.0.0:7447", "--tls", "/certs",
              "--out", "/out", "--clock", "${CLOCK:-real}"]
    volumes:
      - ${CERTS_DIR:-./certs}:/certs:ro
    healthcheck:
      test: ["CMD", "/usr/local/bin/teleop", "healthcheck", "--zenoh", "quic/127.0.0.1:7447",
             "--tls", "/certs"]

  slave:
    command: ["slave", "--scenario", "/scenarios/${SCENARIO:-paper}.toml",
              "--session", "compose", "--connect", "quic/channel-emulator:7447", "--tls", "/certs",
              "--out", "/out", "--clock", "${CLOCK:-real}"]
    volumes:
      - ${CERTS_DIR:-./certs}:/certs:ro

  master:
    command: ["master", "--scenario", "/scenarios/${SCENARIO:-paper}.toml",
              "--session", "compose", "--connect", "quic/channel-emulator:7447", "--tls", "/certs",
              "--out", "/out", "--clock", "${CLOCK:-real}"]
    volumes:
      - ${CERTS_DIR:-./certs}:/certs:ro
