# One image for every bodycast service; compose picks the command. Base: docker/base-image.sh
# (a debootstrapped Debian 12, built locally because no registry can be reached).
FROM bodycast-base:bookworm
ENV PIP_CERT=/etc/ssl/certs/ca-certificates.crt PIP_DISABLE_PIP_VERSION_CHECK=1 PYTHONUNBUFFERED=1 \
    BODYCAST_BIND=0.0.0.0 PATH=/opt/venv/bin:$PATH
COPY requirements.txt /app/requirements.txt
RUN python3 -m venv /opt/venv && pip install -q --no-cache-dir -r /app/requirements.txt
COPY pyproject.toml /app/
COPY schemas /app/schemas
COPY bodycast /app/bodycast
COPY services /app/services
COPY scripts /app/scripts
RUN pip install -q --no-cache-dir --no-deps -e /app && cd /app && bash scripts/fetch-person.sh /app/.assets/makehuman
WORKDIR /data
ENTRYPOINT ["bodycast"]
CMD ["--help"]
