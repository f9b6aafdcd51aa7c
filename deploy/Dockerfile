# An image with the `space` binary for deploy/kubernetes (or any container runtime):
#   docker build -f deploy/Dockerfile -t space-rs:latest .
FROM rust:1-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release -p space-cli && strip target/release/space

FROM debian:bookworm-slim
COPY --from=build /src/target/release/space /usr/local/bin/space
# the sample dataset, so `space train` with no flags works in the container too
COPY --from=build /src/datasets-sample /opt/space/datasets-sample
WORKDIR /opt/space
CMD ["space", "--help"]
