# morphofold in a container: Debian 12 ("bookworm"), the same release as the Makefile targets,
# so the same DOLFINx 0.5.2 / PETSc 3.18 / gmsh 4.8 from Debian's packages.
#
#   docker build -t morphofold .
#   docker run --rm -v "$PWD/outputs:/outputs" morphofold                      # the default demo
#   docker run --rm -v "$PWD/outputs:/outputs" morphofold demo uniform_disc    # any demo by name
#   docker run --rm -v "$PWD/outputs:/outputs" morphofold morphofold demo --list
#   docker run --rm -v "$PWD/outputs:/outputs" morphofold morphofold --help    # any command
# Demos that read TissueFolding's data (wing_disc_*, tissuefolding_*) need it mounted at /data:
#   docker run --rm -v "$PWD/outputs:/outputs" -v /path/to/shared/data:/data:ro morphofold demo wing_disc_ecm
# Outputs land in /outputs/NAME; `demo NAME --small` runs the quick setting of the tests.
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
