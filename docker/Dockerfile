# The teleop image: one static layout, no base image (the project's machines cannot pull any).
# docker/build.sh stages `rootfs/` from the host: the teleop executable (which runs as master,
# slave, channel emulator, collector and healthcheck) and the few shared libraries it links.
FROM scratch
COPY rootfs/ /
ENTRYPOINT ["/usr/local/bin/teleop"]
