# An image for deploy/k8s-sweep-job.yaml: the binary and the shipped sweeps
# and missions. Build from the repository's root:
#     docker build -f deploy/Dockerfile -t trikepilot:latest .
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked

FROM debian:bookworm-slim
COPY --from=build /src/target/release/trikepilot /usr/local/bin/trikepilot
COPY sweeps /opt/trikepilot/sweeps
COPY missions /opt/trikepilot/missions
COPY params /opt/trikepilot/params
WORKDIR /results
ENTRYPOINT []
