"""`dockpilot analyze`: read run logs (MCAP, MAVLink .tlog, CAN), measure, plot, report, convert.

One module per job: `model` (the in-memory log and figure specs), `read_mcap`, `read_tlog`,
`read_can` (one reader per format, `sources.load_log` picks by content), `metrics_run` and
`metrics_wire` (numbers), `figures` (what to draw), `table` (terminal), `plots` (PNG),
`report` (HTML), `parquet`.
"""
