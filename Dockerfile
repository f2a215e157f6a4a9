# morphofold in a container: Debian 12 ("bookworm"), the same release as the Makefile targets,
# so the same DOLFINx 0.5.2 / PETSc 3.18 / gmsh 4.8 from Debian's packages.
#
#   docker build -t morphofold .
#   docker run --rm -v "$PWD/outputs:/outputs" morphofold                      # the default demo
#   docker run --rm -v "$PWD/outputs:/outputs" morphofold demo wing_disc_ecm   # any demo by name
#   docker run --rm -v "$PWD/outputs:/outputs" morphofold morphofold --help    # any command
FROM debian:bookworm

ENV DEBIAN_FRONTEND=noninteractive \
    PYTHONDONTWRITEBYTECODE=1 \
    OMPI_ALLOW_RUN_AS_ROOT=1 \
    OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 \
    MORPHOFOLD_OUTPUT_ROOT=/outputs \
    MORPHOFOLD_DATA_DIR=/data

WORKDIR /opt/morphofold
# The same package list and install script as `make run` / `make test` (install/).
COPY install/ install/
RUN bash install/install-system-packages.sh && rm -rf /var/lib/apt/lists/*

COPY pyproject.toml README.md Makefile ./
COPY morphofold/ morphofold/
COPY demos/ demos/
COPY meshes/ meshes/
RUN make venv && .venv/bin/python install/check_stack.py

ENV PATH=/opt/morphofold/.venv/bin:$PATH
VOLUME ["/outputs"]
ENTRYPOINT ["/opt/morphofold/install/docker-entrypoint.sh"]
CMD ["demo", "default"]
