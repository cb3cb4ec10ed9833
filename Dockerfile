# One image for every service of compose.yaml.
FROM python:3.11-slim
WORKDIR /work
COPY pyproject.toml README.md ./
COPY network ./network
COPY nodes ./nodes
COPY plant ./plant
COPY scenarios ./scenarios
RUN pip install --no-cache-dir -e .
ENTRYPOINT []
