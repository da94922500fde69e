# The replicas' service config in compose.fleet.yaml: events through the Redis stream every replica
# shares (docs/deployment.md). Everything else is the defaults.
service:
  events:
    backend: redis
    redis_url: redis://redis:6379/0
    stream: digitact:events
    max_len: 100000
