# `teleop compare` split across workers: a service per shard, each running its 1/N of the matrix
# (`--shard I/N`: the cells whose index in matrix order is I - 1 modulo N), then `merge`, which
# checks that every shard is there once and of one matrix, and writes compare.csv and REPORT.md
# byte for byte what one machine writes. On a cluster the same two commands run as a Kubernetes
# Indexed Job or a Slurm job array (docs/guide/compare.md).
#
#   docker/build.sh                                                           # once: the image
#   docker-compose -f docker-compose.compare.yml up shard-1 shard-2 shard-3 shard-4
#   docker-compose -f docker-compose.compare.yml run --rm merge
#
# Results land in ./runs/compare-sharded/ (shard-<k>/ and merged/). SEEDS sets the seeds per
# cell (default 3, the default matrix). The image has no shell: every command is spelt out.
version: "2.4"

x-shard: &shard
  image: ${TELEOP_IMAGE:-teleop:local}
  # Only used when the image is missing: it stops with a message naming docker/build.sh.
  build:
    context: docker
    dockerfile: missing-image.Dockerfile
  network_mode: none
  volumes:
    - ${RUNS_DIR:-./runs}/compare-sharded:/out

services:
  shard-1:
    <<: *shard
    command: ["compare", "--shard", "1/4", "--seeds", "${SEEDS:-3}", "--jobs", "1", "--no-plots", "--out", "/out/shard-1"]
  shard-2:
    <<: *shard
    command: ["compare", "--shard", "2/4", "--seeds", "${SEEDS:-3}", "--jobs", "1", "--no-plots", "--out", "/out/shard-2"]
  shard-3:
    <<: *shard
    command: ["compare", "--shard", "3/4", "--seeds", "${SEEDS:-3}", "--jobs", "1", "--no-plots", "--out", "/out/shard-3"]
  shard-4:
    <<: *shard
    command: ["compare", "--shard", "4/4", "--seeds", "${SEEDS:-3}", "--jobs", "1", "--no-plots", "--out", "/out/shard-4"]
  merge:
    <<: *shard
    command: ["compare", "merge", "/out/shard-1", "/out/shard-2", "/out/shard-3", "/out/shard-4", "--out", "/out/merged"]
