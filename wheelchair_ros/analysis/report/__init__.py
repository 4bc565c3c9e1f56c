"""Writing analysis results: tables (CSV + YAML) and plots (matplotlib, Agg)."""
