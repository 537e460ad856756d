# Prometheus scraping wheelgrid servers: one job, one target per server.
# The token is a viewer's API token (docs/deploy.md, "Monitoring"), kept in a file
# readable by Prometheus only.
scrape_configs:
  - job_name: wheelgrid
    scrape_interval: 15s
    metrics_path: /metrics
    authorization:
      type: Bearer
      credentials_file: /etc/prometheus/wheelgrid.token
    static_configs:
      - targets: ["10.0.0.5:8080", "10.0.0.6:8080", "10.0.0.7:8080"]
