# sketchfaced in a container (README "Deployment"). From the repository root:
#   docker build -f deploy/Dockerfile -t sketchface .
#   docker run -d -p 8080:8080 -v sketchface-data:/var/lib/sketchface sketchface
# The volume holds sketchface.db (the sessions). The models are trained at
# build time into /usr/local/share/sketchface/models, so a start only loads
# them. The container runs as the unprivileged user sketchface (uid 10001).

# ---- build: the browser client's modules, compile (no tests: cmocka is not
# installed here) and train ----
FROM debian:bookworm AS build
RUN apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
      build-essential pkg-config meson ninja-build \
      libopenmesh-dev libdraco-dev liblapacke-dev libopenblas-dev zlib1g-dev \
      libhttp-parser-dev libwslay-dev libssl-dev libjansson-dev libsqlite3-dev \
      libmeshoptimizer-dev libtinygltf-dev \
      nodejs npm ca-certificates \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
# web/build.sh vendors three.js (npm ci) into web/, which meson installs.
RUN rm -rf build* node_modules web/vendor \
    && bash web/build.sh \
    && meson setup /build --buildtype=release --prefix=/usr/local -Dwerror=true \
    && meson compile -C /build \
    && meson install -C /build --tags runtime --no-rebuild \
    && mkdir -p /usr/local/share/sketchface/models \
    && for c in characters/*/; do \
         n=$(basename "$c"); \
         /usr/local/bin/sketchface-train "$c" -o /usr/local/share/sketchface/models/"$n".skfm --quiet; \
       done

# ---- run: the runtime libraries only, an unprivileged user ----
FROM debian:bookworm-slim
RUN apt-get update -q && DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
      libopenmesh1 libdraco7 liblapacke libopenblas0-pthread zlib1g \
      libhttp-parser2.9 libwslay1 libssl3 libjansson4 libsqlite3-0 libstdc++6 \
      libmeshoptimizer2d libtinygltf2d curl \
    && rm -rf /var/lib/apt/lists/* \
    && useradd --system --uid 10001 --home-dir /var/lib/sketchface --create-home sketchface
COPY --from=build /usr/local /usr/local
USER sketchface
VOLUME /var/lib/sketchface
EXPOSE 8080 8081
HEALTHCHECK --interval=30s --timeout=3s CMD curl -fsS http://127.0.0.1:8080/healthz || exit 1
# SIGTERM (docker stop) drains in-flight requests and exits 0.
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/sketchfaced", \
            "--listen", "0.0.0.0:8080", "--listen-binary", "0.0.0.0:8081", \
            "--characters", "/usr/local/share/sketchface/characters", \
            "--web", "/usr/local/share/sketchface/web", \
            "--models", "/usr/local/share/sketchface/models", \
            "--data", "/var/lib/sketchface"]
