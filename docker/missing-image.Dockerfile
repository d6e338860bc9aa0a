# What `docker compose up` builds when the teleop image does not exist yet: nothing can be, since
# the image is made FROM scratch out of the host's release binary and its shared libraries,
# which only docker/build.sh can gather. So this stops the build with a message that says what
# to run (compose prints the path it could not find).
FROM scratch
COPY ["teleop image missing: run docker/build.sh first, then docker compose up again/", "/"]
