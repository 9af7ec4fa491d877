# Picked up automatically by `snakemake` run from the repository root.
cores: 2
resources:
  - can_bus=1          # hardware rules share one CAN bus: never two at once
printshellcmds: true
show-failed-logs: true
rerun-incomplete: true
rerun-triggers: [mtime, params, input, code]
# Snakemake's job rate limit (default 100 jobs a second) wakes its scheduler every second
# to re-run job selection, which stats the inputs of every ready job: with the sessions'
# dozens of ready jobs that kept 20-40 % of a core busy here. No local run submits 1000
# jobs a minute, so this only stops the once-a-second wake-up; a finished job still
# starts the next at once.
max-jobs-per-timespan: 1000/60s
