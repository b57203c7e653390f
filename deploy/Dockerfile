# The wdd binary in a small image, for the Kubernetes Job (deploy/k8s) or any container runner.
#   docker build -f deploy/Dockerfile -t REGISTRY/wdd:VERSION .
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY src src
COPY benches benches
COPY examples examples
# The Python package is a workspace member: its manifest must be there (it is not built).
COPY python/Cargo.toml python/Cargo.toml
COPY python/src python/src
RUN cargo build --release --locked --bin wdd

FROM debian:bookworm-slim
RUN apt-get update && apt-get install -y --no-install-recommends ca-certificates \
    && rm -rf /var/lib/apt/lists/*
COPY --from=build /src/target/release/wdd /usr/local/bin/wdd
COPY pipeline.toml /etc/wdd/pipeline.toml
ENTRYPOINT ["/usr/local/bin/wdd"]
