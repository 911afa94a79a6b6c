"""Reports: figures, HTML/Markdown/JSON reports, Foxglove MCAP, regression comparison."""
