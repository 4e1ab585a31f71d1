# One image for every Brooks service; the command picks which (see compose.yaml).
FROM python:3.11-slim-bookworm
WORKDIR /brooks
COPY pyproject.toml README.md ./
COPY brooks brooks
COPY services services
COPY viewer viewer
RUN pip install --no-cache-dir .
ENTRYPOINT ["brooks"]
