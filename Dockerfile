# The project's image: the coordinator, the Ray head and the Ray workers all run it, so what the cluster runs
# is what the tests run. It installs the project exactly as the README does (`pip install .`).
#
#   docker build -t gait-campaign .
FROM python:3.11-slim-bookworm

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    # Offscreen rendering for `campaign replay --video` and `campaign report` (EGL through Mesa).
    MUJOCO_GL=egl

# libegl1/libgl1: MuJoCo's offscreen renderer (replays and reports); physics needs neither.
RUN apt-get update \
 && apt-get install -y --no-install-recommends libegl1 libgl1 \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /app
COPY . /app
RUN pip install . \
 && campaign --help > /dev/null

# A non-root user; Ray writes its session files under /tmp.
RUN useradd --create-home --uid 1000 campaign && chown -R campaign /app
USER campaign

CMD ["campaign", "--help"]
